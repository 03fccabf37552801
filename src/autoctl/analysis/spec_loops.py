"""A controller spec's loops as the analyses read them: :class:`PILoop` (one loop's law, gains, CV and MV).

:func:`pi_loops_from_spec` reads a :class:`~autoctl.controller.spec.ControllerSpec` at a parameter
vector into one :class:`PILoop` per loop (PI, PID with its filter, or any other law through its own
error feedback); :func:`spec_input_mixing` gives its static decoupler as the plant-input map. The
margins (:mod:`autoctl.analysis.robustness`), the goals and the exports close these loops around
the linearized plant.

A cascade loop (:mod:`autoctl.controller.laws.cascade`) also reads a secondary measurement: its
:class:`PILoop` names the plant's measurements (``measurement_names``), and the analyses close it on
the plant's CVs and measurements together (``LinearModel.measured``), its margins read with the loop
broken at its MV (the inner and outer loops together).

A spec with valve-position control (:mod:`autoctl.controller.valve_position`) is not a set of loops
one MV each: :func:`pi_loops_from_spec` refuses it (:func:`whole_controller_only` says why:
loop-at-a-time margins, the MIMO disk margin, the goals' frequency-domain figures and the
python-control export do not analyse the VPC yet), and :func:`spec_feedback` gives its whole
controller (the loops; the VPC in series after the fast MV's row; a cascade's inner loop on its
measurement's column) for the closed-loop eigenvalues and linear responses, closed on
:func:`spec_plant_outputs`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..controller.laws import ControlLaw, PIDLaw, PILaw
from ..errors import UserInputError

__all__ = ["PILoop", "eigenvalues_of_whole_controller", "pi_loops_from_spec", "spec_feedback", "spec_input_mixing",
           "spec_plant_outputs", "whole_controller_only"]


@dataclass(frozen=True)
class PILoop:
    """One PI loop in normalized coordinates.

    Attributes:
        cv_index: row of the CV in the linear model's ``C`` (the plant's CV order).
        mv_index: column of the MV in the linear model's ``B`` (the plant's MV order).
        sign: +1 or -1, the sign of the steady-state gain from the MV to the CV.
        kp: proportional gain (dimensionless, normalized MV per normalized CV), >= 0.
        ki: integral gain, 1 / model time unit, >= 0 (0 gives a P-only loop).
        name: a label for reports, e.g. ``"T_out<-F_fuel"``.
        kd: derivative gain, normalized MV x time unit per normalized CV, >= 0 (0: a PI loop).
        derivative_filter_s: the derivative filter's time constant ``Tf`` (model time unit), > 0;
            required when ``kd > 0``.
    """

    cv_index: int
    mv_index: int
    sign: int
    kp: float
    ki: float
    name: str = ""
    kd: float = 0.0
    derivative_filter_s: float | None = None
    #: the spec's own law and gains where the loop is neither PI nor PID (:func:`pi_loops_from_spec`)
    control_law: ControlLaw | None = None
    law_gains: dict | None = None
    #: the plant's secondary measurements, in order, where the law reads one (a cascade): the analyses
    #: then close the loops on the CVs and these (``LinearModel.measured``)
    measurement_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.sign not in (1, -1):
            raise UserInputError("PILoop.sign", f"must be +1 or -1, got {self.sign!r}.")
        for label, value in (("kp", self.kp), ("ki", self.ki), ("kd", self.kd)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise UserInputError(f"PILoop.{label}", f"must be a finite number >= 0, got {value!r}.",
                                     "gains are magnitudes; the loop sign carries the direction.")
        if self.kd > 0:
            tf = self.derivative_filter_s
            if not (isinstance(tf, (int, float)) and math.isfinite(tf) and tf > 0):
                raise UserInputError("PILoop.derivative_filter_s", f"must be a positive number when kd > 0, got {tf!r}.",
                                     "give the derivative filter's time constant Tf (e.g. Td / 10).")

    @property
    def has_derivative(self) -> bool:
        return self.kd > 0

    @property
    def law(self) -> ControlLaw:
        """The loop's law (:mod:`autoctl.controller.laws`): PID with its filter where ``kd > 0``, else PI.
        The set-point weights do not enter here (margins and eigenvalues act on the error)."""
        if self.control_law is not None:
            return self.control_law
        if self.has_derivative:
            return PIDLaw(self.sign, float(self.derivative_filter_s))
        return PILaw(self.sign)

    @property
    def gains(self) -> dict[str, float]:
        if self.law_gains is not None:
            return dict(self.law_gains)
        gains = {"kp": self.kp, "ki": self.ki}
        return {**gains, "kd": self.kd} if self.has_derivative else gains


def pi_loops_from_spec(spec, plant, theta: Sequence[float] | None = None) -> tuple[PILoop, ...]:
    """The :class:`PILoop` list of a :class:`~autoctl.controller.spec.ControllerSpec` at ``theta``.

    Args:
        spec: the controller spec (loops, signs, parameter layout).
        plant: the :class:`~autoctl.plant.contract.PlantContract` (for the CV/MV order).
        theta: parameters in the spec's layout; default the spec's initial values.
    """
    theta_arr = spec.theta_initial if theta is None else np.asarray(theta, float).reshape(-1)
    if theta_arr.shape != (spec.n_parameters,):
        raise UserInputError("theta", f"has {theta_arr.size} entries, the controller has {spec.n_parameters}.")
    refusal = whole_controller_only(spec)
    if refusal is not None:
        raise UserInputError(*refusal)
    cv_index = {c.name: j for j, c in enumerate(plant.cvs)}
    mv_index = {m.name: j for j, m in enumerate(plant.mvs)}
    pid = set(getattr(spec, "pid_loops", ()))

    def derivative(i: int, lp) -> dict:
        if i in pid:
            return {"kd": float(theta_arr[spec.parameter_index(i, "kd")]), "derivative_filter_s": lp.derivative_filter_s}
        if lp.structure != "pi":  # another law: analysed through its own error feedback
            law = lp.law()
            measured = tuple(m.name for m in plant.measurements) if law.measurement_inputs else ()
            return {"control_law": law, "law_gains": spec.loop_gains(theta_arr, i), "measurement_names": measured}
        return {}

    return tuple(
        PILoop(cv_index=cv_index[lp.cv], mv_index=mv_index[lp.mv], sign=int(lp.sign),
               kp=float(theta_arr[spec.parameter_index(i, "kp")]), ki=float(theta_arr[spec.parameter_index(i, "ki")]),
               name=f"{lp.cv}<-{lp.mv}", **derivative(i, lp))
        for i, lp in enumerate(spec.loops)
    )


def whole_controller_only(spec) -> tuple[str, str, str] | None:
    """Why ``spec`` is analysed only as a whole controller (closed-loop eigenvalues and simulation, no
    loop-at-a-time margins): ``(field, problem, fix)`` for a :class:`~autoctl.errors.UserInputError`, or
    None for a spec whose every loop runs from one CV's error to one MV."""
    what = ("loop-at-a-time margins, the MIMO disk margin, the goals' frequency-domain figures and the "
            "python-control export do not analyse")
    judge = "judge it by its closed-loop eigenvalues (analysis.loop_stability.spec_stability) and simulation, "
    if getattr(spec, "valve_position", None) is not None:
        return ("controller_spec.valve_position",
                f"{what} a valve-position (mid-ranging) loop yet: its VPC drives the spare MV "
                f"{spec.valve_position.slow_mv!r} from the fast MV's position, not from a CV.",
                judge + "or drop valve_position (in a design: ControllerSpecStrategy(mid_ranging='off') when margin "
                "goals are asked for).")
    return None


def eigenvalues_of_whole_controller(spec) -> bool:
    """Whether ``spec``'s closed-loop eigenvalues come from its whole controller on every mode
    (:func:`spec_feedback` on :func:`spec_plant_outputs`): valve-position control, and a loop that reads
    a secondary measurement, whose modes the loops' fixed-mode census (one of CVs and MVs) cannot hold."""
    return whole_controller_only(spec) is not None or _reads_measurements(spec)


def spec_plant_outputs(spec, linear):
    """The plant outputs ``spec``'s controller (:func:`spec_feedback`) reads: ``linear`` itself, or with a
    cascade loop its CVs and secondary measurements (``linear.measured()``)."""
    return linear.measured() if _reads_measurements(spec) else linear


def _reads_measurements(spec) -> bool:
    return any(law.measurement_inputs for law in spec.laws)


def spec_input_mixing(spec, plant) -> np.ndarray | None:
    """A spec's decoupler as the plant-input map ``M`` the analyses take (``decoupler=``), None for a
    decentralized spec (:meth:`~autoctl.controller.spec.ControllerSpec.input_mixing`)."""
    mixing = getattr(spec, "input_mixing", None)
    return None if mixing is None else mixing([m.name for m in plant.mvs])


def spec_feedback(spec, plant, theta: Sequence[float] | None, dt: float | None):
    """The whole controller of ``spec`` at ``theta`` (error ``e = r - y`` of every CV in, every MV out;
    :class:`~autoctl.controller.laws.Matrices`, sampled at ``dt`` or continuous with ``None``): the
    loops' laws (:func:`~autoctl.controller.laws.decentralized_feedback`) and, with valve-position
    control, the VPC in series after the fast MV (:func:`~autoctl.controller.valve_position.with_valve_position`).
    With a cascade loop the controller also reads the plant's secondary measurements (one column each
    after the CVs', error ``-m``): close it on :func:`spec_plant_outputs`.
    A decoupler is not applied here (the analyses close ``P M`` instead, :func:`spec_input_mixing`)."""
    from ..controller.laws import decentralized_feedback
    from ..controller.valve_position import with_valve_position

    theta_arr = spec.theta_initial if theta is None else np.asarray(theta, float).reshape(-1)
    cv_names, mv_names = [c.name for c in plant.cvs], [m.name for m in plant.mvs]
    laws = spec.laws
    K = decentralized_feedback([(law, spec.loop_gains(theta_arr, i), cv_names.index(lp.cv), mv_names.index(lp.mv))
                                for i, (lp, law) in enumerate(zip(spec.loops, laws))], len(cv_names), len(mv_names), dt,
                               measurement_names=[m.name for m in plant.measurements] if _reads_measurements(spec) else ())
    vp = getattr(spec, "valve_position", None)
    if vp is None:
        return K
    vpc = vp.law().error_feedback(spec.valve_position_gains(theta_arr), dt)
    return with_valve_position(K, vpc, mv_names.index(vp.fast_mv), mv_names.index(vp.slow_mv))
