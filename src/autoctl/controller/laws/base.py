"""What a control law is: the protocol every loop law (PI, PID, ...) implements.

A *law* is one loop's controller from its set-point ``r`` and measurement ``y`` (normalized
coordinates, the model's time unit) to its MV contribution ``u`` (normalized, added to the
feedforward, then clipped to the actuator bounds by the engine). An instance carries the loop's
fixed settings (sign, filters, set-point weights); the tunable gains are passed in, as CasADi symbols
to :meth:`ControlLaw.casadi_step` and as numbers to the linear forms. Everything a consumer needs
comes from the instance:

* :attr:`ControlLaw.structure` (``"pi"``, ``"pid"``, ...): the key of the law in the registry
  (:mod:`autoctl.controller.laws`) and the discriminator of a spec's loop;
* :attr:`ControlLaw.parameters`: the tunable gains (:class:`LawParameter`: kind, unit, which box
  factors and search scale the tuner uses);
* :attr:`ControlLaw.state_names`: the controller states the law keeps (the engine carries them);
* :meth:`ControlLaw.casadi_step`: the discrete step the engine compiles;
* :meth:`ControlLaw.state_space`: the sampled law as a python-control ``StateSpace`` with named
  signals (inputs ``<cv>_sp``, ``<cv>`` and any measured disturbance the law uses; output ``<mv>``),
  or its continuous form with ``dt=None``;
* :meth:`ControlLaw.error_feedback`: the part that acts on the error ``e = r - y`` (for margins and
  closed-loop eigenvalues, which do not depend on where the set-point enters);
* :meth:`ControlLaw.describe`: a short text for the report.

The controller state of a whole spec is laid out by *slot*: the first state of every loop (each
law's integrator) in loop order, then every loop's second state, and so on (see
:func:`autoctl.controller.laws.state_layout`).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


@dataclass(frozen=True)
class LawParameter:
    """One tunable gain of a law.

    Attributes:
        kind: the parameter kind in a :class:`~autoctl.controller.spec.ParameterSpec` (``"kp"``).
        label: the name prefix of the spec's parameter (``"Kp"`` gives ``Kp_<cv>``).
        unit: what the value is measured in (normalized coordinates, model time unit).
        box_factors: which of the design's box-factor settings bound its local tuning box
            (``"kp"``: ``kp_box``, ``"ki"``: ``ki_box``).
        log_scale: searched on a log scale whatever its range (else log only where the range spans
            10x or more, :mod:`autoctl.tuning.box`).
    """

    kind: str
    label: str
    unit: str
    box_factors: str
    log_scale: bool


@dataclass(frozen=True)
class LoopSignals:
    """What a law sees at one control instant (normalized; CasADi SX or floats).

    ``y``, ``r``: the loop's measured CV and set-point; ``r_nominal``: the CV's nominal (a float);
    ``disturbances``: every measured disturbance by name, ``disturbance_nominals`` their nominals
    (floats), for laws that act on one (:attr:`ControlLaw.disturbance_inputs`); ``measurements``,
    ``measurement_nominals``: the plant's secondary measurements likewise, for laws that close an inner
    loop on one (:attr:`ControlLaw.measurement_inputs`); ``feedforward``: the feedforward's move of the
    loop's MV from its nominal, ``u_ff - u_nom`` (normalized; 0 without a rule), which the engine adds
    to the law's output and a cascade also carries into its inner set-point.
    """

    y: Any
    r: Any
    r_nominal: float
    disturbances: Mapping[str, Any] = field(default_factory=dict)
    disturbance_nominals: Mapping[str, float] = field(default_factory=dict)
    measurements: Mapping[str, Any] = field(default_factory=dict)
    measurement_nominals: Mapping[str, float] = field(default_factory=dict)
    feedforward: Any = 0.0


@dataclass(frozen=True)
class CasadiLawStep:
    """What :meth:`ControlLaw.casadi_step` returns (CasADi SX expressions).

    ``u`` is the law's MV contribution (before feedforward and saturation); ``integrand`` the error
    the integrator integrates, which the engine's anti-windup may modify; ``next_state(integrand)``
    the law's states one control interval later given the (possibly modified) integrand, in
    :attr:`ControlLaw.state_names` order. ``integrand_sign`` and ``integrand_gains`` are the sign and
    ``{"kp", "ki"}`` of the PI that integrand feeds into ``u``, which the anti-windup's back-calculation
    reads, where they are not the loop's own (a cascade's inner loop); None: the loop's.
    """

    u: Any
    integrand: Any
    next_state: Callable[[Any], list]
    integrand_sign: int | None = None
    integrand_gains: Mapping[str, Any] | None = None


@dataclass(frozen=True)
class Matrices:
    """``z+ = A z + B w``, ``u = C z + D w`` (or ``dz/dt = ...`` when continuous), NumPy arrays.

    ``slots``: which of the law's states (indices into :attr:`ControlLaw.state_names`) the rows of
    ``A`` are, where a minimal form left some out (None: all of them).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    slots: tuple[int, ...] | None = None

    @property
    def state_slots(self) -> tuple[int, ...]:
        return tuple(range(self.A.shape[0])) if self.slots is None else self.slots


class LoopSpec(BaseModel):
    """One CV–MV pair of a :class:`~autoctl.controller.spec.ControllerSpec` and its fixed law settings.

    Each law module subclasses it with ``structure: Literal["<name>"]`` (the discriminator of the
    spec's loops) and the law's settings, and returns its law from :meth:`law`.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    cv: str
    mv: str
    sign: Literal[1, -1] = Field(description="sign of the steady-state gain d(cv)/d(mv)")

    def law(self) -> "ControlLaw":
        raise NotImplementedError

    def check_against(self, plant, index: int) -> None:
        """Law-specific checks against the plant (a ``PlantContract``; ``index`` is the loop's place in
        the spec, for the error's field name); raise :class:`~autoctl.errors.SpecError`. The pair
        itself is checked by the spec."""


class ControlLaw(ABC):
    """One loop's control law (see the module docstring). Subclasses set the class attributes."""

    #: the registry key and the spec's loop discriminator
    structure: ClassVar[str]
    #: the tunable gains, in the spec's parameter order for a loop
    parameters: ClassVar[tuple[LawParameter, ...]]
    #: state names (the loop's CV is appended: ``I_<cv>``)
    state_prefixes: ClassVar[tuple[str, ...]]
    #: whether :meth:`initial_state` reads the first measurement (else the states start at zero)
    starts_from_measurement: ClassVar[bool] = False
    #: the spec's loop model for this law (a :class:`LoopSpec` subclass)
    loop_spec: ClassVar[type[LoopSpec]]

    def __init__(self, sign: int, cv: str = "y", mv: str = "u") -> None:
        if sign not in (1, -1):
            raise ValueError(f"{type(self).__name__}.sign: must be +1 or -1, got {sign!r}")
        self.sign, self.cv, self.mv = int(sign), cv, mv

    # ----------------------------------------------------------------- layout
    @classmethod
    def parameter_kinds(cls) -> tuple[str, ...]:
        return tuple(p.kind for p in cls.parameters)

    @property
    def state_names(self) -> list[str]:
        return [f"{prefix}_{self.cv}" for prefix in self.state_prefixes]

    @property
    def n_states(self) -> int:
        return len(self.state_prefixes)

    def initial_state(self, y0: float, r0: float) -> list[float]:
        """The states at the start of a run, given the first measurement and set-point."""
        return [0.0] * self.n_states

    # ----------------------------------------------------------------- the step the engine runs
    @property
    def disturbance_inputs(self) -> tuple[str, ...]:
        """Measured disturbances the law acts on (inputs after ``r``, ``y`` in :meth:`matrices`)."""
        return ()

    @property
    def measurement_inputs(self) -> tuple[str, ...]:
        """Secondary measurements the law closes an inner loop on (inputs after the disturbances in
        :meth:`matrices`, and after ``e`` in :meth:`error_feedback`, which reads each as ``0 - m``)."""
        return ()

    @abstractmethod
    def casadi_step(self, gains: Mapping[str, Any], states: Sequence[Any], signals: LoopSignals,
                    dt: float) -> CasadiLawStep:
        """The law over one control interval ``dt`` (see :class:`CasadiLawStep`); ``gains`` by kind,
        ``states`` in :attr:`state_names` order."""

    # ----------------------------------------------------------------- linear forms
    @abstractmethod
    def matrices(self, gains: Mapping[str, float], dt: float | None) -> Matrices:
        """The law's state-space matrices with inputs ``[r, y, *disturbance_inputs]`` (deviations
        from the nominal) and output ``u``, states as :attr:`state_names`; sampled (zero-order hold, as the engine runs
        it) with ``dt``, continuous with ``dt=None``."""

    @abstractmethod
    def error_feedback(self, gains: Mapping[str, float], dt: float | None, *, minimal: bool = False) -> Matrices:
        """The law's action on the error ``e = r - y`` alone (input ``e``, then one per
        :attr:`measurement_inputs`, the measurement's error from a zero set-point ``-m``; output ``u``).

        ``minimal=True`` leaves out states without effect at these gains (an integrator at ``ki = 0``,
        whose pole on the stability boundary would spoil an eigenvalue census).
        """

    def state_space(self, dt: float | None, gains: Mapping[str, float]):
        """:meth:`matrices` as a python-control ``StateSpace`` with named signals."""
        import control

        m = self.matrices(gains, dt)
        names = dict(inputs=[f"{self.cv}_sp", self.cv, *self.disturbance_inputs, *self.measurement_inputs],
                     outputs=[self.mv], states=self.state_names,
                     name=f"{self.structure}_{self.cv}")
        if dt is None:
            return control.ss(m.A, m.B, m.C, m.D, **names)
        return control.ss(m.A, m.B, m.C, m.D, float(dt), **names)

    def describe(self, time_unit: str = "") -> str:
        """A short description for the report (structure and fixed settings)."""
        return self.structure.upper()

    # ----------------------------------------------------------------- helpers
    @staticmethod
    def _zoh_filter(tf: float, dt: float | None) -> tuple[float, float]:
        """``(a, b)`` of the first-order filter ``w' = (v - w) / Tf``: continuous ``w' = a w + b v``, or
        its zero-order-hold equivalent ``w+ = a w + b v``."""
        if dt is None:
            return -1.0 / tf, 1.0 / tf
        a = math.exp(-dt / tf)
        return a, 1.0 - a
