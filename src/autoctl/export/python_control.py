"""The design as python-control systems, for margins, Bode plots and step responses in your own code.

A thin adapter over :func:`autoctl.analysis.robustness.loop_systems`, the loop building the
evidence's margins come from: the same linearization of the normalized plant at its nominal point
(:func:`autoctl.analysis.linear.linearize`), the same decentralized PI(D) controller, the same
sampling (zero-order hold, ``I[k+1] = I[k] + dt e[k]``, the ZOH derivative filter, the one-interval
measurement delay of a plant with feedthrough; a spec's static decoupler ``D`` in the controller,
``K = D K_loops``, exactly as the engine mixes the loops' outputs). Only names are added here, so margins computed
from these systems are the evidence's (:meth:`ControlSystems.robustness` recomputes them).

Coordinates are the normalized ones the controller works in (``u_n``, ``y_n``; the affine maps to
physical units are in :attr:`ControlSystems.scaling`); time is in the model's unit. Feedforward,
actuator limits and anti-windup are not in a linear system and are left out, as in the evidence.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..analysis.linear import LinearModel, linearize
from ..analysis.robustness import (MarginRequirements, PILoop, analyze_robustness, loop_systems, pi_loops_from_spec,
                                   spec_input_mixing)

__all__ = ["ControlSystems", "control_systems", "control_systems_of_run"]


@dataclass(frozen=True)
class ControlSystems:
    """python-control ``StateSpace`` systems of one design (normalized coordinates, model time unit).

    Attributes:
        plant, plant_sampled: the linearized plant, MVs -> CVs (sampled: ZOH at ``sample_time_s``).
        controller, controller_sampled: the controller, errors ``e_<cv>`` -> MVs (with a decoupler
            ``D K_loops``: the MVs the plant receives).
        controllers, controllers_sampled: per loop (``"<cv><-<mv>"``), that loop's controller alone
            (error in, the loop's output ``v`` out: before any decoupler).
        decoupler: the spec's decoupler as a plant-input map (MVs x MVs, ``u = M v``), or None.
        closed_loop, closed_loop_sampled: every loop closed; inputs the set-points ``<cv>_sp``,
            outputs the CVs then the MVs.
        sample_time_s: the control interval the engine runs (model time unit).
        scaling: per signal ``{"offset": o, "gain": g}`` with ``value_n = o + g * value``.
    """

    plant: Any
    plant_sampled: Any
    controller: Any
    controller_sampled: Any
    controllers: dict[str, Any]
    controllers_sampled: dict[str, Any]
    closed_loop: Any
    closed_loop_sampled: Any
    sample_time_s: float
    scaling: dict[str, dict[str, float]]
    linear: LinearModel = field(repr=False)
    loops: tuple[PILoop, ...] = field(repr=False)
    decoupler: Any = None

    def robustness(self, *, sampled: bool = True, requirements: MarginRequirements | None = None):
        """:func:`~autoctl.analysis.robustness.analyze_robustness` of these loops (the evidence's figures)."""
        return analyze_robustness(self.linear, self.loops, sample_time_s=self.sample_time_s if sampled else None,
                                  requirements=requirements or MarginRequirements(), decoupler=self.decoupler)


def control_systems(plant, spec, theta, sample_time_s: float) -> ControlSystems:
    """:class:`ControlSystems` of ``spec`` at ``theta`` on ``plant`` (a :class:`PlantContract`)."""
    import control

    linear = linearize(plant)
    loops = pi_loops_from_spec(spec, plant, theta)
    for i, lp in enumerate(loops):
        if lp.measurement_names:
            from ..errors import ExportError

            raise ExportError(f"controller_spec.loops[{i}].structure", "the python-control export builds the plant "
                              "and controller on the CVs alone; a cascade also reads a secondary measurement.",
                              "export the cascade as C, Structured Text or the runtime controller (which read it), "
                              "or use analysis.robustness.loop_systems for its plant and controller.")
    decoupler = spec_input_mixing(spec, plant)
    cvs, mvs = [c.name for c in plant.cvs], [m.name for m in plant.mvs]
    errors = [f"e_{cv}" for cv in cvs]
    built = {}
    for label, dt in (("continuous", None), ("sampled", float(sample_time_s))):
        P, K_loops = loop_systems(linear, loops, sample_time_s=dt)
        P = _named(P, mvs, cvs, "plant")
        K_loops = _named(K_loops, errors, mvs, "controller")
        per_loop = {lp.name: _one_loop(K_loops, lp, errors[lp.cv_index], mvs[lp.mv_index]) for lp in loops}
        K = K_loops if decoupler is None else _named(loop_systems(linear, loops, sample_time_s=dt, decoupler=decoupler)[1],
                                                     errors, mvs, "controller")
        junctions = [control.summing_junction(inputs=[f"{cv}_sp", f"-{cv}"], output=f"e_{cv}", name=f"sum_{cv}",
                                              **({} if dt is None else {"dt": dt})) for cv in cvs]
        closed = control.interconnect([P, K, *junctions], inplist=[f"{cv}_sp" for cv in cvs], outlist=cvs + mvs,
                                      inputs=[f"{cv}_sp" for cv in cvs], outputs=cvs + mvs, name="closed_loop",
                                      check_unused=False)
        built[label] = (P, K, per_loop, closed)
    scaling = {c.name: {"offset": float(c.normalization.offset), "gain": float(c.normalization.gain)}
               for c in plant.channels}
    (Pc, Kc, loops_c, closed_c), (Pd, Kd, loops_d, closed_d) = built["continuous"], built["sampled"]
    return ControlSystems(plant=Pc, plant_sampled=Pd, controller=Kc, controller_sampled=Kd, controllers=loops_c,
                          controllers_sampled=loops_d, closed_loop=closed_c, closed_loop_sampled=closed_d,
                          sample_time_s=float(sample_time_s), scaling=scaling, linear=linear, loops=loops,
                          decoupler=decoupler)


def control_systems_of_run(run_dir, *, plant=None) -> ControlSystems:
    """:class:`ControlSystems` of the best controller of a finished run folder."""
    from .run_folder import load_law

    law = load_law(run_dir, plant=plant)
    return control_systems(law.plant, law.spec, law.theta, law.dt_control_s)


def _named(sys, inputs, outputs, name):
    import control

    return control.ss(sys.A, sys.B, sys.C, sys.D, sys.dt, inputs=inputs, outputs=outputs, name=name)


def _one_loop(K, lp: PILoop, error: str, mv: str):
    """Loop ``lp``'s 1 x 1 controller out of the decentralized ``K``: its row and column, and only the
    states that row and column touch (``K`` is block diagonal by loop, so this drops nothing else)."""
    import control

    A, B, C, D = (np.asarray(m) for m in (K.A, K.B, K.C, K.D))
    b, c = B[:, [lp.cv_index]], C[[lp.mv_index], :]
    keep = [s for s in range(A.shape[0]) if b[s, 0] != 0 or c[0, s] != 0]
    return control.ss(A[np.ix_(keep, keep)], b[keep, :], c[:, keep], D[[lp.mv_index]][:, [lp.cv_index]], K.dt,
                      inputs=[error], outputs=[mv], name=lp.name)
