"""Settling-time detection: against the set-point (default) or the paper's final level.

Two rules, recorded in the evidence as ``settling_rule``:

* ``"setpoint"`` (the ``auto`` preset): a response has *settled* at the first instant from which
  ``|y - r|`` stays within ``band`` until the end of the window. A response that levels off outside
  the band (no integral action, saturation) is not settled; :func:`measure_settling_time` reports it
  as an offset ("levels off at 0.585 against 0.6, offset 15 % of the step").
* ``"final_level"`` (``--preset paper``, the paper's event): the response is compared with its own
  final level in the window, so a response sitting at an offset counts as settled.

With the final-level rule a response *departs* when it first moves more than ``band`` away from where it started, and it has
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


SETTLING_RULES = ("setpoint", "final_level")


@dataclass(frozen=True)
class SettlingEvent:
    departed_s: float | None
    settled_s: float | None
    final_level: float
    band: float
    horizon_s: float
    rule: str = "final_level"
    target: float | None = None  # the set-point (setpoint rule)


def setpoint_settling_time(t: np.ndarray, y: np.ndarray, target: float, step: float, *,
                           band_fraction: float = 0.02) -> SettlingEvent:
    """First instant from which ``|y - target|`` stays within ``band_fraction |step|`` to the end (None if never)."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    band = band_fraction * abs(step)
    horizon = float(t[-1])
    if not np.all(np.isfinite(y)):
        return SettlingEvent(None, None, float("nan"), band, horizon, "setpoint", float(target))
    departed = np.flatnonzero(np.abs(y - y[0]) > band)
    k_dep = int(departed[0]) if departed.size else None
    outside = np.flatnonzero(np.abs(y - target) > band)
    k_settle = 0 if outside.size == 0 else int(outside[-1]) + 1
    settled = float(t[k_settle]) if k_settle < len(t) else None
    return SettlingEvent(None if k_dep is None else float(t[k_dep]), settled, float(y[-1]), band, horizon,
                         "setpoint", float(target))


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
    rule: str = "final_level",
    start: float = 0.0,
    time_unit: str = "s",
    raise_hint: str = "max_horizon_s",
) -> SettlingEvent:
    """Run ``probe(horizon_s) -> (t, y)`` on growing windows until a settling event is confirmed.

    ``rule="setpoint"`` judges ``y`` against the set-point ``start + step``; ``"final_level"`` against
    its own final level (the paper). ``raise_hint`` names the setting that raises the window.

    Raises:
        ScenarioError: ``channel`` does not respond, levels off away from the set-point (with the
            offset), or does not settle within ``max_horizon_s``.
    """
    if rule not in SETTLING_RULES:
        raise ValueError(f"unknown settling rule {rule!r}; use one of {SETTLING_RULES}")
    if rule == "setpoint":
        return _measure_against_setpoint(probe, step, channel=channel, band_fraction=band_fraction,
                                         initial_horizon_s=initial_horizon_s, max_horizon_s=max_horizon_s,
                                         start=start, time_unit=time_unit, raise_hint=raise_hint)
    horizon = float(initial_horizon_s)
    last = None
    while True:
        t, y = probe(horizon)
        event = settling_time(t, y, step, band_fraction=band_fraction)
        last = event
        if event.departed_s is None and np.all(np.isfinite(y)) and horizon >= max_horizon_s:
            raise ScenarioError(
                f"{channel} does not respond to a {step:+g} set-point step within {max_horizon_s:g} {time_unit} "
                "(it never leaves the settling band); check the pairing and the controller gains."
            )
        if event.settled_s is not None and event.settled_s <= horizon / 2:
            return event
        if horizon >= max_horizon_s:
            break
        horizon = min(2 * horizon, max_horizon_s)
    detail = "diverges (non-finite output)" if not np.isfinite(last.final_level) else "is still moving at the end"
    raise ScenarioError(
        f"{channel} never settles within the maximum horizon of {max_horizon_s:g} {time_unit} under the initial "
        f"controller: it {detail}. Raise the window ({raise_hint}), or revise the initial gains."
    )


def probe_windows(initial_horizon_s: float, max_horizon_s: float, predicted_s: float | None) -> list[float]:
    """The windows :func:`measure_settling_time` runs when the response settles at ``predicted_s``.

    Its doubling sequence from ``initial_horizon_s`` (capped at ``max_horizon_s``), less the windows a
    prediction shows too short: a window ``W`` confirms a settling time up to ``W / 2``, so ``W`` is left
    out while ``2 W <= predicted_s`` (the response would have to settle four times faster than
    predicted for it to serve), and the sequence ends at the first window that confirms ``predicted_s``.
    ``predicted_s`` None: the first window only (nothing is known). The windows stay on the doubling
    grid, so a probe started at the first of them measures what the full sequence would.
    """
    h = float(initial_horizon_s)
    if predicted_s is None:
        return [h]
    while 2 * h <= predicted_s and h < max_horizon_s:
        h = min(2 * h, max_horizon_s)
    out = [h]
    while predicted_s > h / 2 and h < max_horizon_s:
        h = min(2 * h, max_horizon_s)
        out.append(h)
    return out


#: The linear set-point response (:func:`linear_setpoint_settling`) is read over this many slowest
#: closed-loop time constants: a mode of unit weight has decayed to 0.7 % there, inside the 2 % band.
LINEAR_SETTLING_HORIZON = 5.0
#: At most this many samples of that response (beyond it, every ``stride``-th interval: the settling
#: time is then known to a few stride intervals, enough to choose the probe's doubling windows).
LINEAR_SETTLING_SAMPLES = 20_000


def linear_setpoint_settling(loop, n_states: int, cv_index: int, step_n: float, *, dt: float,
                             band_fraction: float = 0.02, max_horizon_s: float | None = None) -> dict:
    """The set-point rule (:func:`setpoint_settling_time`) on the *linear* sampled loop ``loop``
    (:class:`~.loop_stability.SampledLoop`) after a ``step_n`` step of CV ``cv_index``'s set-point.

    ``{"settled_s", "slowest_time_s", "horizon_s", "n_states"}`` (model time unit; ``n_states`` the plant's,
    passed through for work estimates); ``settled_s`` None when the loop is not stable or has not settled
    within ``LINEAR_SETTLING_HORIZON`` slowest closed-loop time constants (at most ``max_horizon_s``).
    """
    from .loop_stability import setpoint_step_error

    rho = float(np.max(np.abs(np.linalg.eigvals(loop.M)), initial=0.0))
    out = {"settled_s": None, "slowest_time_s": None, "horizon_s": None, "n_states": int(n_states)}
    if not rho < 1.0:
        return out
    slowest = -dt / np.log(rho) if rho > 0 else dt
    horizon = LINEAR_SETTLING_HORIZON * slowest
    horizon = min(horizon, max_horizon_s) if max_horizon_s else horizon
    n = max(int(np.ceil(horizon / dt)), 1)
    stride = max(1, -(-n // LINEAR_SETTLING_SAMPLES))  # a long response is read coarsely: bounded cost
    e = setpoint_step_error(loop, cv_index, n, stride=stride)
    t = np.arange(e.shape[0]) * stride * dt
    ev = setpoint_settling_time(t, step_n * (1.0 - e[:, cv_index]), step_n, step_n, band_fraction=band_fraction)
    out.update(settled_s=ev.settled_s, slowest_time_s=float(slowest), horizon_s=float(n * dt))
    return out


def settling_probe_plan(loop, n_states: int, steps: dict, *, dt: float, band_fraction: float = 0.02,
                        initial_horizon_s: float = 50.0, max_horizon_s: float = 2000.0, time_unit: str = "s") -> dict:
    """Per CV (``steps``: ``{cv index: (name, set-point step)}``), the windows the settling probe needs:
    ``{name: {"predicted": linear_setpoint_settling(...), "windows_s": probe_windows(...), "initial_horizon_s"}}``.

    Raises:
        ScenarioError: the windows of all CVs together would simulate more than
            :data:`~.timescales.MAX_STATE_STEPS_PER_WINDOW` state-steps; the message names the settling
            time, the slowest closed-loop mode, the windows and the work, and what to change.
    """
    from .timescales import MAX_STATE_STEPS_PER_WINDOW, override_hint

    out = {}
    for i, (cv, step) in steps.items():
        predicted = linear_setpoint_settling(loop, n_states, i, step, dt=dt, band_fraction=band_fraction,
                                             max_horizon_s=max_horizon_s)
        windows = probe_windows(initial_horizon_s, max_horizon_s, predicted["settled_s"])
        out[cv] = {"predicted": predicted, "windows_s": windows, "initial_horizon_s": windows[0]}
    work = {cv: sum(p["windows_s"]) / dt * n_states for cv, p in out.items()}
    total = sum(work.values())
    if total <= MAX_STATE_STEPS_PER_WINDOW:
        return out
    cv = max(work, key=work.get)
    p = out[cv]["predicted"]
    settles = (f"does not settle {cv} within {p['horizon_s']:.4g} {time_unit}" if p["settled_s"] is None
               else f"settles {cv} only after {p['settled_s']:.4g} {time_unit}")
    slowest = "" if p["slowest_time_s"] is None else f" (slowest closed-loop time constant {p['slowest_time_s']:.4g} {time_unit})"
    raise ScenarioError(
        f"the initial controller's linearized closed loop {settles}{slowest}; measuring every CV's settling at the "
        f"{dt:g} {time_unit} control interval needs windows of {', '.join(f'{w:.4g}' for w in out[cv]['windows_s'])} "
        f"{time_unit} for {cv} alone, about {int(total):,} state-steps of simulation ({n_states} states), more than the "
        f"{MAX_STATE_STEPS_PER_WINDOW:,} a design's settling probes may use. The initial gains are too slow for this "
        "plant (a slow closed-loop mode; with several loops, often their interaction): give faster initial gains (a "
        f"controller spec of your own), a longer control interval ({override_hint('dt_control')}), or a shorter "
        f"settling window ({override_hint('settling_max_horizon')}).")


def _measure_against_setpoint(probe, step, *, channel, band_fraction, initial_horizon_s, max_horizon_s, start,
                              time_unit, raise_hint) -> SettlingEvent:
    target = start + step
    horizon = float(initial_horizon_s)
    while True:
        t, y = probe(horizon)
        event = setpoint_settling_time(t, y, target, step, band_fraction=band_fraction)
        if not np.all(np.isfinite(y)):
            raise ScenarioError(f"{channel} diverges (non-finite output) after a {step:+g} set-point step under the "
                                "initial controller; revise the initial gains.")
        if event.settled_s is not None and event.settled_s <= horizon / 2:
            return event
        if horizon >= max_horizon_s:
            break
        horizon = min(2 * horizon, max_horizon_s)
    # Only the longest window can tell a slow approach from a response that has levelled off.
    gap_end, gap_mid = abs(y[-1] - target), abs(y[len(y) // 2] - target)
    if event.settled_s is None and abs(gap_mid - gap_end) <= 0.05 * gap_end:
        raise ScenarioError(
            f"{channel} levels off at {y[-1]:.4g} against the set-point {target:.4g} (normalized), an offset of "
            f"{gap_end / abs(step) * 100:.1f} % of the step, after {horizon:g} {time_unit}: the initial controller "
            "does not remove the offset (no integral action, or a saturated MV). Revise the initial gains or the "
            "step size.")
    offset = abs(y[-1] - target) / abs(step) * 100
    raise ScenarioError(
        f"{channel} does not settle within {band_fraction * 100:g} % of the step around its set-point in the maximum "
        f"window of {max_horizon_s:g} {time_unit} under the initial controller (still {offset:.1f} % of the step away "
        f"and moving at the end). Raise the window ({raise_hint}), or revise the initial gains.")


def setpoint_offsets(result, scenario, *, step_n: float | None = None) -> dict:
    """End-of-segment set-point offsets ``|y - r| / step`` (fractions) of every CV in every set-point segment.

    ``step_n`` defaults to the largest segment offset of the scenario. Returns ``{"per_segment":
    [{"label", "cv", "offset"}], "max": float}`` (``max`` over CVs and segments; 0 without segments).
    """
    segs = [s for s in scenario.segments if s.channel in result.cv_names]
    step = step_n if step_n is not None else max((abs(s.offset_n) for s in scenario.segments), default=0.0)
    rows = []
    if step <= 0:
        return {"per_segment": rows, "max": 0.0}
    t = np.asarray(result.t)
    for seg in segs:
        k = int(np.searchsorted(t, seg.end_s - 1e-9)) - 1
        k = min(max(k, 0), len(t) - 1)
        for i, cv in enumerate(result.cv_names):
            rows.append({"label": seg.label, "cv": cv,
                         "offset": float(abs(result.y_n[k, i] - result.r_n[k, i]) / step)})
    return {"per_segment": rows, "max": max((r["offset"] for r in rows), default=0.0)}
