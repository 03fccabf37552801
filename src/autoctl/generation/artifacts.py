"""Result schemas of the generated strategies and their semantic validation.

A strategy's return value (JSON data from the sandbox) is accepted only if it passes its schema and
the semantic rules of its task; every failure is an :class:`ArtifactRejected` whose reason goes back
to the backend as repair feedback. Evidence the strategy *reports* (probed gains) is not taken on
trust: the pairing's gain matrix is recomputed here with the library's own probe at the settings the
strategy declared, and the RGA and Niederlinski index are recomputed from it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ..analysis.interaction import niederlinski_index, relative_gain_array
from ..analysis.probes import ProbeSettings, step_gain_matrix
from ..analysis.timescales import analyze_dynamics, linear_gain_matrices
from ..controller.spec import ControllerSpec
from ..errors import ArtifactRejected, AutoctlError
from ..simulation.scenario import Scenario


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

    def mv_for(self, cv: str) -> str:
        return next(p.mv for p in self.pairs if p.cv == cv)


def _schema_error(what: str, exc: ValidationError) -> ArtifactRejected:
    parts = []
    for err in exc.errors()[:5]:
        loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
        parts.append(f"{loc}: {err['msg']}")
    more = f" (+{len(exc.errors()) - 5} more)" if len(exc.errors()) > 5 else ""
    return ArtifactRejected("schema", f"the returned {what} does not match its schema: " + "; ".join(parts) + more)


def _finite_matrix(name: str, M, shape) -> np.ndarray:
    arr = np.asarray(M, float) if len(M) else np.zeros(shape)
    if arr.shape != shape:
        raise ArtifactRejected("semantics", f"{name} has shape {arr.shape}, expected {shape} (CVs x channels).")
    if not np.all(np.isfinite(arr)):
        raise ArtifactRejected("semantics", f"{name} contains non-finite values.")
    return arr


def validate_pairing(raw: Any, plant, *, dt_control_s: float = 0.25, rk4_substeps: int = 4) -> PairingResult:
    """Schema, permutation, and evidence checks; returns the result with recomputed evidence."""
    try:
        result = PairingResult.model_validate(raw)
    except ValidationError as exc:
        raise _schema_error("pairing", exc) from None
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
        G_ref, Gd_ref, horizon, settings_dict = lin["G_u"], lin["G_d"], float(lin["horizon_s"] or 0.0), {
            "method": "linearization", "kind": lin["method"]}
        if not np.allclose(G, G_ref, rtol=1e-6, atol=1e-9) or not np.allclose(Gd, Gd_ref, rtol=1e-6, atol=1e-9):
            raise ArtifactRejected(
                "semantics", "gain_matrix/disturbance_gain_matrix do not match the linearization's gains; report the "
                "matrices plant.linear_gains returns.")
    else:
        # Verify the evidence with the trusted probe at the declared settings.
        try:
            settings = ProbeSettings(**{k: float(v) for k, v in result.probe.items()})
        except (TypeError, ValueError) as exc:
            raise ArtifactRejected("semantics", f"probe: not valid probe settings ({exc}).") from None
        if settings.dt_control_s != dt_control_s:
            raise ArtifactRejected("semantics", f"probe.dt_control_s is {settings.dt_control_s}, the design uses {dt_control_s}.")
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
    try:
        rga = relative_gain_array(G_ref)
    except ValueError as exc:
        raise ArtifactRejected("semantics", f"gain_matrix: {exc}.") from None
    pairing = [mvs.index(result.mv_for(cv)) for cv in cvs]
    for i, j in enumerate(pairing):
        if rga[i, j] <= 0:
            raise ArtifactRejected(
                "semantics", f"pairs: {cvs[i]}<->{mvs[j]} sits on a negative relative gain ({rga[i, j]:.4g})."
            )
    ordered = [Pair(cv=cv, mv=result.mv_for(cv)) for cv in cvs]
    return result.model_copy(update={
        "pairs": ordered,
        "gain_matrix": np.asarray(G_ref).tolist(),
        "disturbance_gain_matrix": np.asarray(Gd_ref).tolist(),
        "rga": rga.tolist(),
        "niederlinski_index": niederlinski_index(G_ref, pairing),
        "probe_horizon_s": horizon,
        "probe": settings_dict,
        "open_loop_unstable": dynamics.open_loop_unstable,
    })


def validate_controller_spec(raw: Any, plant, pairing: PairingResult) -> ControllerSpec:
    """Schema, plant fit, pairing agreement and sign consistency with the probed gains."""
    try:
        spec = ControllerSpec.model_validate(raw)
    except ValidationError as exc:
        raise _schema_error("controller spec", exc) from None
    try:
        spec.check_against(plant)
    except AutoctlError as exc:
        raise ArtifactRejected("semantics", str(exc)) from None
    cvs, mvs = [c.name for c in plant.cvs], [c.name for c in plant.mvs]
    for i, lp in enumerate(spec.loops):
        expected = pairing.mv_for(lp.cv)
        if lp.mv != expected:
            raise ArtifactRejected("semantics", f"loops[{i}]: {lp.cv} is paired with {expected}, not {lp.mv}.")
        gain = pairing.gain_matrix[cvs.index(lp.cv)][mvs.index(lp.mv)]
        # An unstable channel's stabilizing sign can be opposite to its steady-state gain (an odd number of
        # unstable real poles); there the linearized closed-loop check, not the gain's sign, decides.
        if np.sign(gain) != lp.sign and not pairing.open_loop_unstable:
            raise ArtifactRejected(
                "semantics", f"loops[{i}].sign is {lp.sign} but the probed gain {lp.cv}/{lp.mv} is {gain:.4g}."
            )
    return spec


def validate_scenario(raw: Any, plant, *, dt_control_s: float = 0.25) -> Scenario:
    """Schema, channels and ranges, grid alignment, a settling time for every CV, coverage."""
    try:
        scenario = Scenario.model_validate(raw)
    except ValidationError as exc:
        raise _schema_error("scenario", exc) from None
    try:
        scenario.check_against(plant, dt_control_s)
    except AutoctlError as exc:
        raise ArtifactRejected("semantics", str(exc)) from None
    cvs = [c.name for c in plant.cvs]
    missing = [cv for cv in cvs if cv not in scenario.settling_times_s]
    if missing:
        raise ArtifactRejected("semantics", f"settling_times_s: no measured settling time for {missing}.")
    bad = {k: v for k, v in scenario.settling_times_s.items() if not (np.isfinite(v) and v > 0)}
    if bad:
        raise ArtifactRejected("semantics", f"settling_times_s: not positive finite times: {bad}.")
    stepped = {(e.signal, e.channel) for e in scenario.events}
    uncovered = [cv for cv in cvs if ("setpoint", cv) not in stepped]
    uncovered += [d.name for d in plant.disturbances if ("disturbance", d.name) not in stepped]
    if uncovered:
        raise ArtifactRejected("semantics", f"events: channels {uncovered} are never stepped; the scenario must cover them.")
    return scenario
