"""Design options and checks around the tuner: trust region, margin screening, robustness record.

The design stages call these so that orchestration keeps only the order of things:

* :func:`resolve_trust_region` and :func:`resolve_margin_requirements` turn ``design()``
  options into checked settings (the ``paper`` preset keeps the paper's fixed box);
* :func:`linearize_plant` linearizes the normalized plant at nominal and summarizes it;
* :func:`assess` computes the margins of baseline and best (:mod:`autoctl.analysis.robustness`)
  and the per-CV change, for the evidence, the result and the report (:class:`Assessment`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..analysis.spec_loops import whole_controller_only
from ..analysis.robustness import (MarginCheck, MarginRequirements, RobustnessResult, analyze_robustness, pi_loops_from_spec,
                                   spec_input_mixing)
from ..errors import UserInputError
from ..evidence.jsonable import jsonable
from ..simulation.metrics import CVChange, per_cv_changes
from ..tuning.trust_region import TrustRegionConfig

__all__ = ["Assessment", "assess", "linearization_summary", "linearize_plant", "margin_screen",
           "resolve_margin_requirements", "resolve_penalize_fragile", "resolve_penalize_validation", "resolve_trust_region", "robustness_record"]

#: Presets that keep the paper's fixed local box and schedule (Table II must reproduce).
FIXED_BOX_PRESETS = ("paper",)
#: Presets that penalize candidates below the minimum margins by default.
MARGIN_SCREENED_PRESETS = ("auto",)


def _settings(kind, value, field: str):
    """``value`` as a ``kind`` dataclass: an instance, a mapping of its fields, or None (defaults)."""
    if value is None:
        return kind()
    if isinstance(value, kind):
        return value
    if isinstance(value, Mapping):
        names = {f.name for f in dataclasses.fields(kind)}
        unknown = sorted(set(value) - names)
        if unknown:
            raise UserInputError(f"{field}.{unknown[0]}", f"unknown setting(s) {unknown}.", f"use {sorted(names)}.")
        return kind(**dict(value))
    raise UserInputError(field, f"must be a {kind.__name__}, a dict of its fields or None, got {value!r}.")


def resolve_trust_region(option: Any, preset: str) -> TrustRegionConfig | None:
    """The trust-region settings for ``design(trust_region=option)``.

    ``None`` (the default) turns it on except for the ``paper`` preset; ``False`` turns it off;
    ``True``, a dict of :class:`TrustRegionConfig` fields or an instance turns it on.
    """
    if option is None:
        return None if preset in FIXED_BOX_PRESETS else TrustRegionConfig()
    if option is False:
        return None
    if option is True:
        return TrustRegionConfig()
    return _settings(TrustRegionConfig, option, "trust_region")


def resolve_margin_requirements(option: Any) -> MarginRequirements:
    """``design(margin_requirements=...)``: a :class:`MarginRequirements`, a dict of its fields or None."""
    return _settings(MarginRequirements, option, "margin_requirements")


def resolve_penalize_validation(option: Any, preset: str, *, constrained: bool) -> bool:
    """``design(penalize_validation_failures=...)``: None means on for the ``auto`` preset of a design
    tuned on J alone; never for a design tuned to constraints (goals: the policy's ``constrained``), whose
    constrained objective the validation steps do not enter."""
    if option is None:
        return preset in MARGIN_SCREENED_PRESETS and not constrained
    if not isinstance(option, bool):
        raise UserInputError("penalize_validation_failures", f"must be True, False or None, got {option!r}.")
    return option and not constrained


def resolve_penalize_fragile(option: Any, preset: str) -> bool:
    """``design(penalize_fragile=...)``: None means on for the ``auto`` preset only."""
    if option is None:
        return preset in MARGIN_SCREENED_PRESETS
    if not isinstance(option, bool):
        raise UserInputError("penalize_fragile", f"must be True, False or None, got {option!r}.")
    return option


def linearization_summary(linear) -> dict[str, Any]:
    """The linearization's matrices, the names of their rows and columns, and the open-loop eigenvalues,
    JSON-ready (a plant with secondary measurements: their rows ``Cm``, ``Dm``, ``Dmd`` too)."""
    eig = np.linalg.eigvals(linear.A) if linear.A.size else np.zeros(0)
    out = {
        "coordinates": "normalized MVs/CVs/disturbances, physical states, model time unit",
        "A": linear.A.tolist(), "B": linear.B.tolist(), "C": linear.C.tolist(), "D": linear.D.tolist(),
        "Bd": linear.Bd.tolist(), "Dd": linear.Dd.tolist(),
        "eigenvalues": [[float(e.real), float(e.imag)] for e in eig],
    }
    names = linear.names
    if names is not None:
        out["signals"] = {"states": list(names.states), "mvs": list(names.mvs), "cvs": list(names.cvs),
                          "disturbances": list(names.disturbances), "time_unit": names.time_unit,
                          **({"measurements": list(names.measurements)} if names.measurements else {})}
    if linear.n_measurements:
        out |= {"Cm": linear.Cm.tolist(), "Dm": linear.Dm.tolist(), "Dmd": linear.Dmd.tolist()}
    return out


def margin_screen(linear, spec, plant, *, sample_time_s: float, requirements: MarginRequirements):
    """The check the objective runs on each candidate before simulating it (the closed-loop eigenvalues
    alone for a valve-position spec, whose margins are not analysed yet)."""
    if whole_controller_only(spec) is not None:
        from ..analysis.loop_stability import StabilityScreen

        return StabilityScreen(linear, spec, plant, sample_time_s=sample_time_s)
    return MarginCheck(linear, spec, plant, sample_time_s=sample_time_s, requirements=requirements)


def robustness_record(linear, spec, plant, thetas: Mapping[str, Any], *, sample_time_s: float,
                      requirements: MarginRequirements, penalized: bool) -> tuple[dict[str, Any], dict[str, RobustnessResult]]:
    """Margins of each labelled controller (``{"baseline": theta0, "optimized": theta*}``).

    Returns the JSON-ready evidence entry and the typed results by label.
    """
    if whole_controller_only(spec) is not None:
        return _whole_controller_record(linear, spec, plant, thetas, sample_time_s=sample_time_s,
                                      requirements=requirements, penalized=penalized), {}
    decoupler = spec_input_mixing(spec, plant)
    results = {label: analyze_robustness(linear, pi_loops_from_spec(spec, plant, theta), sample_time_s=sample_time_s,
                                         requirements=requirements, decoupler=decoupler)
               for label, theta in thetas.items()}
    entry = {
        "analysis": "linearized normalized plant at nominal + decentralized PI, sampled at the control interval "
                    "(zero-order hold); feedforward does not move closed-loop eigenvalues"
                    + ("" if decoupler is None else "; with the spec's static decoupler D (controller M K, each loop "
                       "broken at its own output on the decoupled plant P D)"),
        "sample_time_s": sample_time_s,
        "requirements": dataclasses.asdict(requirements),
        "candidates_penalized": penalized,
        **{label: res.to_dict() for label, res in results.items()},
    }
    return entry, results




def _whole_controller_record(linear, spec, plant, thetas, *, sample_time_s, requirements, penalized) -> dict[str, Any]:
    """A mid-ranging spec's entry: the closed-loop eigenvalues of each controller, and the margins'
    refusal (:func:`~autoctl.analysis.spec_loops.whole_controller_only` names what is not analysed yet)."""
    from ..analysis.loop_stability import spec_stability

    reason = str(UserInputError(*whole_controller_only(spec)))
    return {"analysis": "linearized normalized plant at nominal, the loops and the valve-position loop closed, "
                        "sampled at the control interval (zero-order hold): eigenvalues only",
            "margins_not_analysed": reason, "sample_time_s": sample_time_s,
            "requirements": dataclasses.asdict(requirements), "candidates_penalized": penalized,
            "closed_loop": {label: spec_stability(plant, spec, theta, sample_time_s, lin=linear).as_dict()
                            for label, theta in thetas.items()}}


def linearize_plant(plant) -> tuple[Any, dict[str, Any]]:
    """The linearization of the normalized plant at nominal and its summary for the evidence.

    A plant CasADi cannot differentiate still designs: the linearization is then None, the summary
    says why, and no margins are computed or screened.
    """
    from ..analysis.linear import linearize

    try:
        linear = linearize(plant)
    except Exception as exc:  # noqa: BLE001 - any failure here only costs the margins
        return None, {"error": f"{type(exc).__name__}: {exc}"}
    return linear, linearization_summary(linear)


@dataclass(frozen=True)
class Assessment:
    """The margins of both controllers and the per-CV change of one design."""

    linearization: dict[str, Any] | None
    robustness_entry: dict[str, Any] | None
    robustness: dict[str, RobustnessResult] = field(default_factory=dict)
    cv_changes: dict[str, CVChange] = field(default_factory=dict)

    def evidence_fields(self) -> dict[str, Any]:
        """The :class:`~autoctl.evidence.record.EvidenceRecord` fields this assessment fills."""
        return {"linearization": self.linearization,
                "robustness": None if self.robustness_entry is None else jsonable(self.robustness_entry),
                "cv_changes": {cv: jsonable(c.as_dict()) for cv, c in self.cv_changes.items()}}


def assess(linear, linearization: dict[str, Any] | None, spec, plant, *, theta_baseline, theta_best,
           baseline_metrics, best_metrics, sample_time_s: float, requirements: MarginRequirements,
           penalized: bool) -> Assessment:
    """Margins of the baseline and the best controller (when ``linear`` exists) and the per-CV change."""
    entry, results = None, {}
    if linear is not None:
        entry, results = robustness_record(linear, spec, plant, {"baseline": theta_baseline, "optimized": theta_best},
                                           sample_time_s=sample_time_s, requirements=requirements, penalized=penalized)
    return Assessment(linearization, entry, results, per_cv_changes(baseline_metrics, best_metrics))
