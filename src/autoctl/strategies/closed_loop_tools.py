"""The strategy context's closed-loop tools: what a candidate controller spec does on the plant.

:class:`ClosedLoopTools` is a part of :class:`~autoctl.strategies.context.StrategyContext` (a mixin,
so strategy code calls ``ctx.settling_time(...)`` as before): a closed-loop step probe through the
engine, the settling probe, the settling the linearized sampled loop predicts, and the probe's
windows from it. Each takes a spec as a dict (or a :class:`~autoctl.controller.spec.ControllerSpec`)
and returns plain data. It uses the context's plant (``_plant``), control interval (``_dt``), RK4
substeps (``_rk4``), ``cv_names``, ``time_unit`` and cached linearization (``_linear_dynamics``).
"""

from __future__ import annotations

import numpy as np

from ..analysis.probes import closed_loop_step_probe
from ..analysis.settling import measure_settling_time
from ..controller.spec import ControllerSpec
from ..evidence.jsonable import plain

__all__ = ["ClosedLoopTools"]


class ClosedLoopTools:
    """A candidate spec on the plant: step probes, settling and its linear prediction (module docstring)."""

    def closed_loop_step_probe(self, spec, cv: str, step_n: float = 0.1, horizon_s: float = 200.0) -> dict:
        """Closed-loop set-point step on ``cv`` under ``spec`` (dict): ``{"t", "y_n", "u_n", "failed"}``."""
        s = spec if isinstance(spec, ControllerSpec) else ControllerSpec.model_validate(spec)
        r = closed_loop_step_probe(self._plant, s, cv, step_n, horizon_s, dt_control_s=self._dt, rk4_substeps=self._rk4)
        return {
            "t": plain(r.t),
            "y_n": {n: plain(r.y_n[:, i]) for i, n in enumerate(r.cv_names)},
            "u_n": {n: plain(r.u_n[:, i]) for i, n in enumerate(r.mv_names)},
            "failed": r.failed,
            "failure_reason": r.failure_reason,
        }

    def settling_time(
        self, spec, cv: str, step_n: float = 0.1, band_fraction: float = 0.02,
        initial_horizon_s: float = 50.0, max_horizon_s: float = 2000.0, rule: str = "final_level",
        and_back: bool = False,
    ) -> dict:
        """Settling probe of ``cv`` after a ``step_n`` set-point step under ``spec``.

        ``rule="setpoint"``: settled once ``|y - r|`` stays within ``band_fraction`` of the step to the end
        of the window; ``"final_level"``: the paper's departure-then-settle against the window's final level.
        ``and_back``: also the return to the nominal once the step has settled (held twice its settling
        time), and ``settled_s`` the slower of the two (``settled_back_s`` the return's): near an extremum
        of the CV the return is the slow one, the loop gain vanishing at the nominal.
        Raises ScenarioError if ``cv`` never settles within ``max_horizon_s`` or levels off at an offset.
        """
        s = spec if isinstance(spec, ControllerSpec) else ControllerSpec.model_validate(spec)
        i = self.cv_names.index(cv)
        start = self._plant.cvs[i].nominal_n

        def probe(horizon_s):
            r = closed_loop_step_probe(self._plant, s, cv, step_n, horizon_s, dt_control_s=self._dt,
                                       rk4_substeps=self._rk4)
            return r.t, r.y_n[:, i]

        hint = "design(max_horizon=...), --max-horizon or MODEL_METADATA.control.max_horizon"
        ev = measure_settling_time(probe, step_n, channel=cv, band_fraction=band_fraction,
                                   initial_horizon_s=initial_horizon_s, max_horizon_s=max_horizon_s, rule=rule,
                                   start=start, time_unit=self.time_unit, raise_hint=hint)
        out = {"departed_s": ev.departed_s, "settled_s": ev.settled_s, "band": ev.band,
               "horizon_s": ev.horizon_s, "final_level_n": ev.final_level, "rule": rule}
        if not and_back:
            return out
        hold = 2.0 * float(ev.settled_s)

        def probe_back(horizon_s):
            r = closed_loop_step_probe(self._plant, s, cv, step_n, horizon_s, dt_control_s=self._dt,
                                       rk4_substeps=self._rk4, back_at_s=hold)
            k0 = int(np.searchsorted(r.t, hold - 1e-9 * max(hold, 1.0)))
            return r.t[k0:] - r.t[k0], r.y_n[k0:, i]

        back = measure_settling_time(probe_back, -step_n, channel=cv, band_fraction=band_fraction,
                                     initial_horizon_s=max(initial_horizon_s, float(ev.settled_s)),
                                     max_horizon_s=max_horizon_s, rule=rule, start=start + step_n,
                                     time_unit=self.time_unit, raise_hint=hint)
        return {**out, "settled_back_s": back.settled_s, "settled_s": max(float(ev.settled_s), float(back.settled_s))}

    def linear_settling_time(self, spec, cv: str, step_n: float = 0.1, band_fraction: float = 0.02,
                             max_horizon_s: float | None = None) -> dict:
        """Settling of ``cv`` after a ``step_n`` set-point step on the *linearized* sampled loop under ``spec``
        (every loop closed, as the engine runs it): what the settling probe should expect, at no simulation cost.

        The response is read over ``settling.LINEAR_SETTLING_HORIZON`` slowest judged closed-loop time constants
        (at most ``max_horizon_s``) and judged by the set-point rule (:func:`autoctl.analysis.settling.linear_setpoint_settling`).
        Returns ``{"settled_s", "slowest_time_s", "horizon_s", "n_states"}``; ``settled_s`` is None when the
        linear loop is unstable or has not settled within the horizon. The set-point enters as the
        error (the laws' error feedback): exact for PI, without the set-point weights for a PID.
        """
        from ..analysis.settling import linear_setpoint_settling

        loop, n_states = self._spec_loop(spec)
        return plain(linear_setpoint_settling(loop, n_states, self.cv_names.index(cv), step_n, dt=self._dt,
                                              band_fraction=band_fraction, max_horizon_s=max_horizon_s))

    def _spec_loop(self, spec):
        """The sampled linear loop of ``spec`` (:func:`~autoctl.analysis.loop_stability.sampled_loop`) on what
        the loops act on, and the plant's number of states."""
        from ..analysis.loop_stability import loop_census, sampled_loop
        from ..analysis.robustness import pi_loops_from_spec
        from ..controller.laws import decentralized_feedback

        s = spec if isinstance(spec, ControllerSpec) else ControllerSpec.model_validate(spec)
        lin = self._linear_dynamics().linear
        from ..analysis.spec_loops import eigenvalues_of_whole_controller, spec_feedback, spec_plant_outputs

        if eigenvalues_of_whole_controller(s):  # mid-ranging, cascade: the whole controller on every mode
            return (sampled_loop(spec_plant_outputs(s, lin), spec_feedback(s, self._plant, None, self._dt), self._dt),
                    int(lin.A.shape[0]))
        census = loop_census(lin, [(lp.cv, lp.mv) for lp in s.loops], cv_names=self.cv_names, mv_names=self.mv_names)
        part = census.minimal if census.judged_apart else lin
        loops = pi_loops_from_spec(s, self._plant)
        K = decentralized_feedback([(lp.law, lp.gains, lp.cv_index, lp.mv_index) for lp in loops],
                                   part.C.shape[0], part.B.shape[1], self._dt)
        return sampled_loop(part, K, self._dt), int(lin.A.shape[0])

    def settling_probe_plan(self, spec, steps_n: dict, band_fraction: float = 0.02, initial_horizon_s: float = 50.0,
                            max_horizon_s: float = 2000.0) -> dict:
        """Per CV (``steps_n``: ``{cv: set-point step}``), the settling probe's windows from the initial closed
        loop (:func:`autoctl.analysis.settling.settling_probe_plan`): ``{cv: {"predicted":
        linear_settling_time(...), "windows_s": [...], "initial_horizon_s"}}``; pass ``initial_horizon_s`` on
        to :meth:`settling_time`. Raises ScenarioError, in control terms, when the windows of all CVs
        together would simulate more than ``MAX_STATE_STEPS_PER_WINDOW`` state-steps
        (:mod:`autoctl.analysis.timescales`): an initial controller that slow cannot be measured.
        """
        from ..analysis.settling import settling_probe_plan

        loop, n_states = self._spec_loop(spec)
        return plain(settling_probe_plan(loop, n_states, {self.cv_names.index(cv): (cv, float(step)) for cv, step in
                                                          steps_n.items()},
                                         dt=self._dt, band_fraction=band_fraction, initial_horizon_s=initial_horizon_s,
                                         max_horizon_s=max_horizon_s, time_unit=self.time_unit))
