"""Open- and closed-loop probes of the normalized plant, all through the one closed-loop engine.

* :func:`held_step_response`: hold one MV (or disturbance) stepped by ``step_n`` from nominal, open loop.
* :func:`step_gain_matrix`: finite-horizon gains ``dy_n/du_n`` (and ``dy_n/dd_n``) from central
  differences of held-step probes, read at one common horizon.
* :func:`closed_loop_step_probe`: a set-point step on one CV under a controller spec.

Why a *finite-horizon* gain: plants with an inventory (the gas preheater's mass) integrate, so their
true steady-state gain is unbounded. Reading every probe at the same horizon ``T`` gives a finite
matrix whose relative gains still rank the pairings (the integrating channel dominates as it should),
and it is the same matrix a linearization gives at that horizon (:mod:`autoctl.analysis.linear`).
The horizon is chosen as the time the slowest self-regulating response settles, cut short when
any output wanders more than ``max_excursion_n`` away from nominal (integrating channels).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import DesignError
from ..simulation.engine import ClosedLoopEngine, EngineSettings
from ..simulation.result import SimulationResult
from ..simulation.scenario import Scenario, ScenarioEvent


def held_step_response(
    plant,
    channel: str,
    step_n: float,
    horizon_s: float,
    *,
    dt_control_s: float = 0.25,
    rk4_substeps: int = 4,
) -> SimulationResult:
    """Open-loop response to a step of ``step_n`` (normalized) on an MV or disturbance, held from t = 0."""
    c = plant.channel(channel)
    signal = {"mv": "mv", "disturbance": "disturbance"}.get(c.role)
    if signal is None:
        raise ValueError(f"{channel!r} is a {c.role}; a held step needs an MV or a measured disturbance")
    scenario = Scenario(
        name=f"held_step_{channel}",
        duration_s=horizon_s,
        events=[ScenarioEvent(time_s=0.0, signal=signal, channel=channel, value_n=c.nominal_n + step_n)],
    )
    engine = ClosedLoopEngine(plant, None, scenario, EngineSettings(dt_control_s=dt_control_s, rk4_substeps=rk4_substeps))
    return engine.simulate()


@dataclass(frozen=True)
class ProbeSettings:
    """How the gain probes were run (recorded as pairing evidence)."""

    step_n: float = 0.01
    max_horizon_s: float = 600.0
    max_excursion_n: float = 0.2
    settle_fraction: float = 0.02
    dt_control_s: float = 0.25

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class GainProbe:
    """Finite-horizon gain matrices from held-step probes, normalized coordinates.

    ``G_u[i, j] = dy_n[i]/du_n[j]`` and ``G_d[i, k] = dy_n[i]/dd_n[k]``, read at ``horizon_s``.
    ``integrating[i, j]`` flags responses still moving at the horizon (no self-regulation).
    """

    G_u: np.ndarray
    G_d: np.ndarray
    horizon_s: float
    settings: ProbeSettings
    integrating_u: np.ndarray
    cv_names: tuple[str, ...]
    mv_names: tuple[str, ...]
    disturbance_names: tuple[str, ...]
    responses: dict = field(default_factory=dict, repr=False)


def _settle_index(y: np.ndarray, fraction: float) -> int | None:
    """First sample after which ``y`` stays within ``fraction`` of its total change of its final value."""
    change = abs(y[-1] - y[0])
    if change <= 1e-14:
        return 0
    outside = np.flatnonzero(np.abs(y - y[-1]) > fraction * change)
    return 0 if outside.size == 0 else int(outside[-1] + 1)


def step_gain_matrix(plant, settings: ProbeSettings | None = None, *, rk4_substeps: int = 4) -> GainProbe:
    """Central-difference held-step gains of every MV and disturbance on every CV (see module doc).

    Raises:
        DesignError: the plant is open-loop unstable (an open-loop probe would only measure its
            divergence), or the probed gains disagree with the linearization's step response at the
            same horizon (an unstable fixed-step integration, or a strongly nonlinear plant).
    """
    s = settings or ProbeSettings()
    from .timescales import analyze_dynamics

    dynamics = analyze_dynamics(plant)
    unit = plant.time_unit
    if dynamics.open_loop_unstable:
        raise DesignError(
            f"{plant.name} is open-loop unstable ({dynamics.describe()}): open-loop step probes only measure "
            "its divergence. Use the auto preset (preset='auto', --preset auto), which reads the gains from the "
            "linearization and probes only in closed loop under a stabilizing controller.")
    inputs = [c.name for c in plant.mvs] + [c.name for c in plant.disturbances]
    responses = {}
    for name in inputs:
        up = held_step_response(plant, name, +s.step_n, s.max_horizon_s, dt_control_s=s.dt_control_s,
                                rk4_substeps=rk4_substeps)
        down = held_step_response(plant, name, -s.step_n, s.max_horizon_s, dt_control_s=s.dt_control_s,
                                  rk4_substeps=rk4_substeps)
        responses[name] = (up, down)
    t = next(iter(responses.values()))[0].t
    # Horizon: cut where any output leaves the excursion band (integrating channels) ...
    cut = len(t) - 1
    for up, down in responses.values():
        for r in (up, down):
            dev = np.abs(r.y_n - r.y_n[0])
            bad = np.flatnonzero(np.any(dev > s.max_excursion_n, axis=1) | ~np.all(np.isfinite(r.y_n), axis=1))
            if bad.size:
                cut = min(cut, max(int(bad[0]) - 1, 1))
    # ... else where the slowest self-regulating response has settled (twice its settling time).
    settle = 1
    integrating = {}
    for name, (up, down) in responses.items():
        delta = (up.y_n[: cut + 1] - down.y_n[: cut + 1]) / 2
        for i in range(plant.n_cvs):
            y = delta[:, i]
            tail = y[int(0.8 * cut) :]
            moving = abs(tail[-1] - tail[0]) > 0.05 * max(abs(y[-1]), 1e-12) and abs(y[-1]) > 1e-9
            integrating[(i, name)] = bool(moving)
            if not moving:
                k = _settle_index(y, s.settle_fraction)
                if k is not None:
                    settle = max(settle, k)
    k_read = min(cut, max(2 * settle, 1))
    horizon = float(t[k_read])
    G_u = np.zeros((plant.n_cvs, plant.n_mvs))
    G_d = np.zeros((plant.n_cvs, plant.n_disturbances))
    for j, c in enumerate(plant.mvs):
        up, down = responses[c.name]
        G_u[:, j] = (up.y_n[k_read] - down.y_n[k_read]) / (2 * s.step_n)
    for j, c in enumerate(plant.disturbances):
        up, down = responses[c.name]
        G_d[:, j] = (up.y_n[k_read] - down.y_n[k_read]) / (2 * s.step_n)
    integ = np.array([[integrating[(i, c.name)] for c in plant.mvs] for i in range(plant.n_cvs)])
    _check_against_linearization(G_u, dynamics.linear.step_gain(horizon), horizon, s, unit)
    return GainProbe(
        G_u=G_u,
        G_d=G_d,
        horizon_s=horizon,
        settings=s,
        integrating_u=integ,
        cv_names=tuple(c.name for c in plant.cvs),
        mv_names=tuple(c.name for c in plant.mvs),
        disturbance_names=tuple(c.name for c in plant.disturbances),
        responses=responses,
    )


def _check_against_linearization(G_probe, G_lin, horizon, s: ProbeSettings, unit: str) -> None:
    """Refuse an absurd probe: off the linearization's step gain at the same horizon by more than half its size."""
    scale = float(np.max(np.abs(G_lin), initial=0.0))
    worst = float(np.max(np.abs(G_probe - G_lin), initial=0.0))
    if not np.all(np.isfinite(G_probe)) or worst > 0.5 * scale + 1e-9:
        raise DesignError(
            f"the held-step probe gains {np.array2string(np.asarray(G_probe), precision=4)} disagree with the "
            f"linearization's step response {np.array2string(np.asarray(G_lin), precision=4)} at the same horizon "
            f"({horizon:g} {unit}; probe step {s.step_n:g}, control interval {s.dt_control_s:g} {unit}). The fixed-step "
            "integration is probably unstable (a stiff plant) or the plant is strongly nonlinear at this step. "
            "Use the auto preset, which derives the control interval and substeps from the plant, or set a "
            "shorter control interval (design(dt_control_s=...), --dt or MODEL_METADATA.control.dt).")


def closed_loop_step_probe(
    plant,
    spec,
    cv: str,
    step_n: float = 0.1,
    horizon_s: float = 600.0,
    *,
    theta=None,
    dt_control_s: float = 0.25,
    rk4_substeps: int = 4,
    back_at_s: float | None = None,
) -> SimulationResult:
    """Closed-loop response to a set-point step of ``step_n`` on ``cv`` at t = 0 under ``spec``; with
    ``back_at_s``, the set-point returns to its nominal at that time (the run then lasts ``back_at_s +
    horizon_s``)."""
    c = plant.channel(cv)
    events = [ScenarioEvent(time_s=0.0, signal="setpoint", channel=cv, value_n=c.nominal_n + step_n)]
    if back_at_s is not None:
        events.append(ScenarioEvent(time_s=float(back_at_s), signal="setpoint", channel=cv, value_n=c.nominal_n))
    scenario = Scenario(
        name=f"closed_loop_step_{cv}",
        duration_s=horizon_s + (0.0 if back_at_s is None else float(back_at_s)),
        events=events,
    )
    engine = ClosedLoopEngine(plant, spec, scenario, EngineSettings(dt_control_s=dt_control_s, rk4_substeps=rk4_substeps))
    return engine.simulate(spec.theta_initial if theta is None else theta)
