"""Settling-time detection: the paper's departure-then-settle event.

A response *departs* when it first moves more than ``band`` away from where it started, and it has
*settled* at the first later instant from which it stays within ``band`` of its final level for the
rest of the window. ``band`` is ``band_fraction`` (2 %) of the step size.

Because "final level" depends on the window, :func:`measure_settling_time` runs the probe on a
growing window (doubling from ``initial_horizon_s``) until the response has stayed settled for at
least the second half of it, up to ``max_horizon_s``; if it never does, that is a
:class:`ScenarioError`, not a silent default.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import ScenarioError


@dataclass(frozen=True)
class SettlingEvent:
    departed_s: float | None
    settled_s: float | None
    final_level: float
    band: float
    horizon_s: float


def settling_time(t: np.ndarray, y: np.ndarray, step: float, *, band_fraction: float = 0.02) -> SettlingEvent:
    """Departure and settling instants of ``y(t)`` after a step of size ``step`` at ``t[0]``.

    ``settled_s`` is None if the response never departs or is still outside the band at the end.
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    band = band_fraction * abs(step)
    horizon = float(t[-1])
    if not np.all(np.isfinite(y)):
        return SettlingEvent(None, None, float("nan"), band, horizon)
    departed = np.flatnonzero(np.abs(y - y[0]) > band)
    if departed.size == 0:
        return SettlingEvent(None, None, float(y[-1]), band, horizon)
    k_dep = int(departed[0])
    final = float(y[-1])
    outside = np.flatnonzero(np.abs(y[k_dep:] - final) > band)
    k_settle = k_dep if outside.size == 0 else k_dep + int(outside[-1]) + 1
    if k_settle >= len(t):
        return SettlingEvent(float(t[k_dep]), None, final, band, horizon)
    return SettlingEvent(float(t[k_dep]), float(t[k_settle]), final, band, horizon)


def measure_settling_time(
    probe: Callable[[float], tuple[np.ndarray, np.ndarray]],
    step: float,
    *,
    channel: str = "cv",
    band_fraction: float = 0.02,
    initial_horizon_s: float = 50.0,
    max_horizon_s: float = 2000.0,
) -> SettlingEvent:
    """Run ``probe(horizon_s) -> (t, y)`` on growing windows until a settling event is confirmed.

    Raises:
        ScenarioError: if ``channel`` does not depart, or does not settle within ``max_horizon_s``.
    """
    horizon = float(initial_horizon_s)
    last = None
    while True:
        t, y = probe(horizon)
        event = settling_time(t, y, step, band_fraction=band_fraction)
        last = event
        if event.departed_s is None and np.all(np.isfinite(y)) and horizon >= max_horizon_s:
            raise ScenarioError(
                f"{channel} does not respond to a {step:+g} set-point step within {max_horizon_s:g} s "
                "(it never leaves the settling band); check the pairing and the controller gains."
            )
        if event.settled_s is not None and event.settled_s <= horizon / 2:
            return event
        if horizon >= max_horizon_s:
            break
        horizon = min(2 * horizon, max_horizon_s)
    detail = "diverges (non-finite output)" if not np.isfinite(last.final_level) else "is still moving at the end"
    raise ScenarioError(
        f"{channel} never settles within the maximum horizon of {max_horizon_s:g} s under the initial "
        f"controller: it {detail}. Raise max_horizon_s, or revise the initial gains."
    )
