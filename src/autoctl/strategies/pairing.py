"""The pairing strategy: which MV controls which CV, with its evidence.

Everything about the pairing piece lives here: the task (``pairing_strategy.py`` exporting
``select_pairing(ctx)``), the result model :class:`PairingResult`, the semantic rules, and the
templates ``templates/pairing.md.j2`` (task rules of the prompt) and ``templates/pairing.py.j2``
(the offline template backend's module: probe-based RGA pairing).

A result is accepted only if it passes its schema and these rules; every failure is an
:class:`ArtifactRejected` whose reason goes back to the backend as repair feedback. Evidence the
strategy *reports* (probed gains) is not taken on trust: the gain matrix is recomputed with the
library's own probe at the settings the strategy declared, and the RGA and Niederlinski index are
recomputed from it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ..analysis.interaction import niederlinski_index, relative_gain_array
from ..analysis.probes import ProbeSettings, step_gain_matrix
from ..analysis.timescales import analyze_dynamics, linear_gain_matrices
from ..errors import ArtifactRejected, AutoctlError
from .base import DesignOptions, Strategy, TaskSpec


class Pair(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    cv: str
    mv: str


class PairingResult(BaseModel):
    """A one-to-one CV↔MV assignment with its evidence (normalized coordinates)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    schema_version: int = 1
    pairs: list[Pair] = Field(min_length=1)
    gain_matrix: list[list[float]] = Field(description="G_u[cv][mv], finite-horizon held-step gains")
    disturbance_gain_matrix: list[list[float]] = Field(default_factory=list)
    rga: list[list[float]]
    niederlinski_index: float
    probe: dict[str, Any] = Field(description="probe settings (step_n, max_horizon_s, ...), or "
                                  "{'method': 'linearization'} for gains from the linearization")
    probe_horizon_s: float
    rationale: str = ""
    open_loop_unstable: bool = Field(default=False, description="set by the validator from the linearization")
    input_selection: dict[str, Any] | None = Field(
        default=None, description="with more MVs than CVs: the chosen MVs, the candidates and why "
                                  "(ctx.select_inputs); MVs without a CV stay at their nominal")

    def mv_for(self, cv: str) -> str:
        return next(p.mv for p in self.pairs if p.cv == cv)


def _finite_matrix(name: str, M, shape) -> np.ndarray:
    arr = np.asarray(M, float) if len(M) else np.zeros(shape)
    if arr.shape != shape:
        raise ArtifactRejected("semantics", f"{name} has shape {arr.shape}, expected {shape} (CVs x channels).")
    if not np.all(np.isfinite(arr)):
        raise ArtifactRejected("semantics", f"{name} contains non-finite values.")
    return arr


def validate_pairing(raw: Any, plant, *, dt_control_s: float = 0.25, rk4_substeps: int = 4) -> PairingResult:
    """Schema, then :func:`check_pairing` (for direct calls and tests)."""
    return PairingStrategy().validate(raw, plant, {}, DesignOptions(dt_control_s=dt_control_s,
                                                                    rk4_substeps=rk4_substeps))


def _check_probe_bounds(settings: ProbeSettings, max_horizon_s: float | None) -> None:
    """Declared probe settings are replayed by the library: finite, and no longer than the design allows."""
    bad = {k: v for k, v in settings.as_dict().items() if not math.isfinite(v)}
    if bad:
        raise ArtifactRejected("semantics", f"probe: settings {bad} are not finite numbers.")
    if max_horizon_s is not None and not 0 < settings.max_horizon_s <= max_horizon_s:
        raise ArtifactRejected(
            "semantics", f"probe.max_horizon_s is {settings.max_horizon_s:g} s, outside the design's probe bound "
            f"(0, {max_horizon_s:g}] s (probe_max_horizon_s, or the default probe horizon if larger); probe within "
            "it, or raise probe_max_horizon_s.")


def check_pairing(result: PairingResult, plant, *, dt_control_s: float = 0.25, rk4_substeps: int = 4,
                  max_horizon_s: float | None = None) -> PairingResult:
    """The semantic rules on a schema-valid pairing; returns it with recomputed evidence.

    ``max_horizon_s`` bounds the declared probe horizon before the probe is replayed (the design's
    ``probe_max_horizon_s``); ``None`` leaves it unbounded (direct calls on trusted results).
    """
    cvs, mvs = [c.name for c in plant.cvs], [c.name for c in plant.mvs]
    for p in result.pairs:
        if p.cv not in cvs:
            raise ArtifactRejected("semantics", f"pairs: {p.cv!r} is not a CV; CVs are {cvs}.")
        if p.mv not in mvs:
            raise ArtifactRejected("semantics", f"pairs: {p.mv!r} is not an MV; MVs are {mvs}.")
    paired_cvs = [p.cv for p in result.pairs]
    paired_mvs = [p.mv for p in result.pairs]
    for mv in sorted(set(paired_mvs)):
        users = [p.cv for p in result.pairs if p.mv == mv]
        if len(users) > 1:
            raise ArtifactRejected(
                "semantics", f"pairs: MV {mv!r} is paired with {len(users)} CVs {users}; the pairing must be one-to-one."
            )
    for cv in sorted(set(paired_cvs)):
        if paired_cvs.count(cv) > 1:
            raise ArtifactRejected("semantics", f"pairs: CV {cv!r} appears more than once.")
    missing = [cv for cv in cvs if cv not in paired_cvs]
    if missing:
        raise ArtifactRejected("semantics", f"pairs: CVs {missing} have no MV; every CV needs one.")
    G = _finite_matrix("gain_matrix", result.gain_matrix, (len(cvs), len(mvs)))
    Gd = _finite_matrix("disturbance_gain_matrix", result.disturbance_gain_matrix, (len(cvs), plant.n_disturbances))
    dynamics = analyze_dynamics(plant)
    if result.probe.get("method") == "linearization":
        # Verify against the library's own linearization.
        lin = linear_gain_matrices(dynamics)
        G_ref, Gd_ref, horizon = lin["G_u"], lin["G_d"], float(lin["horizon_s"] or 0.0)
        settings_dict = {"method": "linearization", "kind": lin["method"]}
        if not np.allclose(G, G_ref, rtol=1e-6, atol=1e-9) or not np.allclose(Gd, Gd_ref, rtol=1e-6, atol=1e-9):
            raise ArtifactRejected(
                "semantics", "gain_matrix/disturbance_gain_matrix do not match the linearization's gains; report the "
                "matrices ctx.linear_gains returns.")
    else:
        # Verify the evidence with the trusted probe at the declared settings.
        try:
            settings = ProbeSettings(**{k: float(v) for k, v in result.probe.items()})
        except (TypeError, ValueError, OverflowError) as exc:
            raise ArtifactRejected("semantics", f"probe: not valid probe settings ({exc}).") from None
        _check_probe_bounds(settings, max_horizon_s)
        if settings.dt_control_s != dt_control_s:
            raise ArtifactRejected("semantics",
                                   f"probe.dt_control_s is {settings.dt_control_s}, the design uses {dt_control_s}.")
        try:
            probe = step_gain_matrix(plant, settings, rk4_substeps=rk4_substeps)
        except AutoctlError as exc:
            raise ArtifactRejected("semantics", f"probe settings cannot be replayed: {exc}") from None
        if not np.allclose(G, probe.G_u, rtol=1e-6, atol=1e-9) or not np.allclose(Gd, probe.G_d, rtol=1e-6, atol=1e-9):
            raise ArtifactRejected(
                "semantics",
                "gain_matrix/disturbance_gain_matrix do not match held-step probes of the normalized plant at the "
                f"declared probe settings ({settings.as_dict()}); report the matrices plant.probe_gains returns.",
            )
        G_ref, Gd_ref, horizon, settings_dict = probe.G_u, probe.G_d, probe.horizon_s, settings.as_dict()
    for cv, mv in (getattr(plant, "control", None) or {}).get("pairing", {}).items():
        if result.mv_for(cv) != mv:
            raise ArtifactRejected("semantics", f"pairs: {cv} is pinned to {mv} (MODEL_METADATA.control.pairing), "
                                   f"not {result.mv_for(cv)}; keep the pinned pairs.")
    pairing = [mvs.index(result.mv_for(cv)) for cv in cvs]
    square = len(cvs) == len(mvs)
    # With spare MVs the RGA is that of the paired square subsystem (columns in CV order).
    G_rga, rga_pairing = (G_ref, pairing) if square else (np.asarray(G_ref)[:, pairing], list(range(len(cvs))))
    try:
        rga = relative_gain_array(G_rga)
    except ValueError as exc:
        raise ArtifactRejected("semantics", f"gain_matrix: {exc}.") from None
    for i, j in enumerate(rga_pairing):
        if rga[i, j] <= 0:
            raise ArtifactRejected(
                "semantics", f"pairs: {cvs[i]}<->{mvs[pairing[i]]} sits on a negative relative gain ({rga[i, j]:.4g})."
            )
    ordered = [Pair(cv=cv, mv=result.mv_for(cv)) for cv in cvs]
    return result.model_copy(update={
        "pairs": ordered,
        "gain_matrix": np.asarray(G_ref).tolist(),
        "disturbance_gain_matrix": np.asarray(Gd_ref).tolist(),
        "rga": rga.tolist(),
        "niederlinski_index": niederlinski_index(G_rga, rga_pairing),
        "probe_horizon_s": horizon,
        "probe": settings_dict,
        "open_loop_unstable": dynamics.open_loop_unstable,
    })


PAIRING = TaskSpec("pairing", "pairing_strategy.py", "select_pairing", ("select_pairing",))


class PairingStrategy(Strategy):
    """The built-in pairing piece; subclass it and define ``run(self, ctx)`` for a hand-written one."""

    task = PAIRING
    result_model = PairingResult
    what = "pairing"
    prompt_template = "pairing.md.j2"
    offline_template = "pairing.py.j2"

    def task_values(self, plant, options: DesignOptions) -> dict:
        values = super().task_values(plant, options)
        return {**values, "n_mvs": plant.n_mvs, "n_cvs": plant.n_cvs,
                "pinned": dict((getattr(plant, "control", None) or {}).get("pairing") or {})}

    def check(self, result, plant, upstream, options: DesignOptions):
        # The replay's bound: what the design asks for, or what ctx.probe_gains() does by default.
        return check_pairing(result, plant, dt_control_s=options.dt_control_s, rk4_substeps=options.rk4_substeps,
                             max_horizon_s=max(options.probe_max_horizon_s, ProbeSettings.max_horizon_s))
