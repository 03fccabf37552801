"""The controller-spec strategy: loops (each with its structure), signs, gains, feedforward and anti-windup.

Everything about the controller-spec piece lives here: the task (``controller_strategy.py``
exporting ``build_controller_spec(ctx, pairing)``), the result model
(:class:`~autoctl.controller.spec.ControllerSpec`), the semantic rules (fit to the plant, agreement
with the validated pairing, loop signs consistent with the probed gains), and the templates
``templates/controller_spec.md.j2`` and ``templates/controller_spec.py.j2`` (decentralized PI, or PID
where a channel needs it, with static feedforward by steady-state inversion; the paper's, a SIMC or
the auto initial preset; a static decoupler where the paired RGA and a well-conditioned G(0) call for
one, :mod:`autoctl.analysis.decoupling`, unless ``decoupling="off"``). Both name each loop's ``structure`` (schema 2 of the spec); a module that
leaves it out still validates (the schema-1 reading of :mod:`autoctl.controller.spec`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..controller.spec import ControllerSpec
from ..errors import ArtifactRejected, AutoctlError
from .base import DesignOptions, Strategy, TaskSpec
from .pairing import PairingResult

#: The paper's conservative initial gains, per loop (the "paper" preset).
PAPER_KP = 1.0
PAPER_KI = 0.001

CONTROLLER_SPEC = TaskSpec(
    "controller_spec", "controller_strategy.py", "build_controller_spec", ("build_controller_spec",), ("pairing",)
)


def check_controller_spec(spec: ControllerSpec, plant, pairing: PairingResult) -> ControllerSpec:
    """Plant fit, pairing agreement and sign consistency with the probed gains."""
    try:
        spec.check_against(plant)
    except AutoctlError as exc:
        raise ArtifactRejected("semantics", str(exc)) from None
    cvs, mvs = [c.name for c in plant.cvs], [c.name for c in plant.mvs]
    vp = spec.valve_position
    for i, lp in enumerate(spec.loops):
        expected = pairing.mv_for(lp.cv)
        if vp is not None and lp.mv == vp.fast_mv and expected == vp.slow_mv:
            pass  # mid-ranging: the paired MV is the VPC's slow MV, the loop moves the fast one
        elif lp.mv != expected:
            raise ArtifactRejected("semantics", f"loops[{i}]: {lp.cv} is paired with {expected}, not {lp.mv}.")
        gain = pairing.gain_matrix[cvs.index(lp.cv)][mvs.index(lp.mv)]
        # An unstable channel's stabilizing sign can be opposite to its steady-state gain (an odd number of
        # unstable real poles); there the linearized closed-loop check, not the gain's sign, decides.
        if np.sign(gain) != lp.sign and not getattr(pairing, "open_loop_unstable", False):
            raise ArtifactRejected(
                "semantics", f"loops[{i}].sign is {lp.sign} but the probed gain {lp.cv}/{lp.mv} is {gain:.4g}."
            )
    if vp is not None:
        cv = next(lp.cv for lp in spec.loops if lp.mv == vp.fast_mv)
        g_fast, g_slow = (pairing.gain_matrix[cvs.index(cv)][mvs.index(m)] for m in (vp.fast_mv, vp.slow_mv))
        expected_sign = -int(np.sign(g_fast)) * int(np.sign(g_slow))
        if vp.sign != expected_sign:
            raise ArtifactRejected("semantics", f"valve_position.sign is {vp.sign} but the probed gains {cv}/{vp.fast_mv} "
                                   f"({g_fast:.4g}) and {cv}/{vp.slow_mv} ({g_slow:.4g}) give -sign(g_fast) sign(g_slow) "
                                   f"= {expected_sign}.")
    return spec


class ControllerSpecStrategy(Strategy):
    """The built-in controller-spec piece.

    ``ControllerSpecStrategy(reads=("pairing", "my_piece"))`` makes it receive a piece of your own
    as a further argument (the entry becomes ``build_controller_spec(ctx, pairing, my_piece)``).
    """

    task = CONTROLLER_SPEC
    result_model = ControllerSpec
    what = "controller spec"
    prompt_template = "controller_spec.md.j2"
    offline_template = "controller_spec.py.j2"

    #: "auto": the template adds a static decoupler where the plant needs one
    #: (:mod:`autoctl.analysis.decoupling`); "off": decentralized always; "always": the static
    #: decoupler wherever G(0) has one, whatever the rule says (for comparisons).
    decoupling: str = "auto"
    #: "auto": valve-position control of a spare MV where a loop's CV has a fast, short-ranged MV and a
    #: slow one with the range (:mod:`autoctl.analysis.mid_ranging`); "off": never; "always": the best
    #: candidate whatever the ratios (for comparisons).
    mid_ranging: str = "auto"
    #: "auto": a lead-lag feedforward where a single loop's one measured disturbance moves its CV on
    #: another time scale than the MV (:mod:`autoctl.analysis.feedforward`), else the static inversion;
    #: "static": the static inversion always (for comparisons).
    feedforward: str = "auto"
    #: "auto": a cascade where a loop's MV moves a secondary measurement (a monitored CV) much faster
    #: than its CV and a disturbance moves it (:mod:`autoctl.analysis.cascade`); "off": single loops
    #: always; "always": the fastest inner channel whatever the ratios (for comparisons).
    cascade: str = "auto"

    def __init__(self, *, reads: tuple[str, ...] | None = None, decoupling: str = "auto",
                 mid_ranging: str = "auto", feedforward: str = "auto", cascade: str = "auto") -> None:
        from ..errors import UserInputError

        if decoupling not in ("auto", "off", "always"):
            raise UserInputError("ControllerSpecStrategy(decoupling=...)", f"unknown choice {decoupling!r}.",
                                 "use 'auto' (a static decoupler where the RGA and G(0) call for one), 'off' or "
                                 "'always'.")
        if mid_ranging not in ("auto", "off", "always"):
            raise UserInputError("ControllerSpecStrategy(mid_ranging=...)", f"unknown choice {mid_ranging!r}.",
                                 "use 'auto' (valve-position control where a CV has a fast short-ranged MV and a "
                                 "slow spare one with the range), 'off' or 'always'.")
        if feedforward not in ("auto", "static"):
            raise UserInputError("ControllerSpecStrategy(feedforward=...)", f"unknown choice {feedforward!r}.",
                                 "use 'auto' (lead-lag where a disturbance acts on another time scale than the MV) "
                                 "or 'static'.")
        if cascade not in ("auto", "off", "always"):
            raise UserInputError("ControllerSpecStrategy(cascade=...)", f"unknown choice {cascade!r}.",
                                 "use 'auto' (an inner loop on a secondary measurement the MV moves much faster "
                                 "than the CV), 'off' or 'always'.")
        self.decoupling, self.mid_ranging, self.feedforward = decoupling, mid_ranging, feedforward
        self.cascade = cascade
        if reads is not None:
            if "pairing" not in reads:
                from ..errors import UserInputError

                raise UserInputError("ControllerSpecStrategy(reads=...)", "the controller spec must read 'pairing'.",
                                     "keep 'pairing' in reads and add your pieces after it.")
            from dataclasses import replace

            self.task = replace(CONTROLLER_SPEC, reads=tuple(reads))

    def task_values(self, plant, options: DesignOptions) -> dict:
        preset_text = {
            "paper": f"Kp = {PAPER_KP} and Ki = {PAPER_KI} per loop (the paper's conservative preset)",
            "simc": "SIMC PI gains fitted from the probe responses (ctx.simc_pi)",
            "auto": "gains from the plant's linearization: SIMC / unstable-process rules, detuned until the "
                    "linearized loop with all loops closed is stable (ctx.auto_pi)",
        }[options.preset]
        return {**super().task_values(plant, options), "paper_kp": PAPER_KP, "paper_ki": PAPER_KI,
                "preset_text": preset_text, "decoupling": self.decoupling,
                "mid_ranging": self.mid_ranging, "feedforward": self.feedforward, "cascade": self.cascade}

    def check(self, result, plant, upstream: dict[str, Any], options: DesignOptions):
        return check_controller_spec(result, plant, upstream["pairing"])


def validate_controller_spec(raw: Any, plant, pairing: PairingResult) -> ControllerSpec:
    """Schema, then :func:`check_controller_spec` (for direct calls and tests)."""
    return ControllerSpecStrategy().validate(raw, plant, {"pairing": pairing})
