"""The structure rules a controller-spec strategy calls (a mixin of
:class:`~autoctl.strategies.context.StrategyContext`): whether the pairing needs a static decoupler,
valve-position control of a spare MV, or a cascade on a secondary measurement. Each returns plain
data: whether the structure is chosen, why, and the spec's entries and initial gains where it is.
"""

from __future__ import annotations

from ..analysis.timescales import linear_gain_matrices
from ..evidence.jsonable import plain


class StructureTools:
    """Structure rules on the host context's plant (``_plant``, ``_dt``, ``_linear_dynamics()``, names)."""

    def static_decoupler(self, pairs, force: bool = False) -> dict:
        """Whether the pairing ``pairs`` (``[{"cv", "mv"}]``, loop order) needs a static decoupler, from
        the linearization (:func:`autoctl.analysis.decoupling.choose_decoupler`; ``force``: wherever one
        exists): ``{"chosen", "reason", "relative_gains", "condition_number", "dynamic_relative_gain",
        "dynamic_frequency", "matrix", "gain_matrix", "spec"}``, ``spec`` the controller spec's
        ``decoupler`` entry (None when decentralized)."""
        from ..analysis.decoupling import choose_decoupler

        dyn = self._linear_dynamics()
        gains = linear_gain_matrices(dyn)
        choice = choose_decoupler(gains["G_u"], self.cv_names, self.mv_names, [dict(p) for p in pairs],
                                  steady_state=gains["method"] == "steady_state", linear=dyn.linear, dt=self._dt,
                                  force=bool(force))
        return plain({**choice.as_dict(), "spec": choice.spec_entry()})

    def mid_ranging(self, pairs, force: bool = False) -> dict:
        """Whether a loop of ``pairs`` (``[{"cv", "mv"}]``) should instead move a fast, short-ranged MV with a
        valve-position loop returning it to mid-range through a spare, slow MV with the range
        (:func:`autoctl.analysis.mid_ranging.choose_mid_ranging`; ``force``: the best candidate whatever the
        ratios): ``{"chosen", "reason", "pairs", "valve_position", "gains", "candidates"}``; ``pairs`` the
        loops to build (the CV on its fast MV where chosen), ``valve_position`` the spec's entry and
        ``gains`` the VPC's initial ``{"kp", "ki"}`` (its parameters: ``loop`` = the number of loops)."""
        from ..analysis.mid_ranging import choose_mid_ranging

        mvs = self._plant.mvs
        bounds = ([m.normalization.normalize(m.lower) for m in mvs], [m.normalization.normalize(m.upper) for m in mvs])
        return plain(choose_mid_ranging(self._linear_dynamics().linear, [dict(p) for p in pairs], self.cv_names,
                                        self.mv_names, bounds, dt=self._dt, force=bool(force)))

    def cascade(self, pairs, auto: dict, force: bool = False, step_n: float = 0.1) -> dict:
        """Whether a loop of ``pairs`` (``[{"cv", "mv"}]``) should close an inner loop on one of the plant's
        secondary measurements (its monitored CVs) that its MV moves faster and a disturbance moves
        (:func:`autoctl.analysis.cascade.choose_cascade`; ``auto``: ``auto_pi``'s result, whose gains the
        other loops keep; ``force``: the fastest inner channel whatever the ratios; ``step_n``: the scenario's
        set-point step, which with the MV's room bounds the outer gain): ``{"chosen", "reason",
        "loop", "secondary", "sign", "inner_sign", "secondary_gain", "secondary_disturbance_gains", "gains",
        "candidates"}``, ``gains`` the loop's ``{"kp", "ki",
        "kp_inner", "ki_inner"}``."""
        from ..analysis.cascade import choose_cascade

        steps = (getattr(self._plant, "control", None) or {}).get("setpoint_steps") or {}
        choice = plain(choose_cascade(self._linear_dynamics().linear, [dict(p) for p in pairs], self.cv_names,
                                    self.mv_names, [m.name for m in self._plant.measurements],
                                    [dict(lp) for lp in auto["loops"]], dt=self._dt,
                                    slow_time=self._linear_dynamics().slow_time, mv_room=self.mv_room(),
                                    step_n=max([float(step_n)] + [abs(float(v)) for v in steps.values()]),
                                    force=bool(force)))
        gains = choice.pop("secondary_disturbance_gains") or []
        # Only a measured disturbance can move the inner set-point with the feedforward.
        choice["secondary_disturbance_gains"] = {d.name: g for d, g in zip(self._plant.disturbances, gains)
                                                 if d.measured and g != 0.0} if choice["chosen"] else None
        return choice
