"""The schema of a source model's ``MODEL_METADATA`` dict (see docs/source-model.md).

The metadata is parsed with pydantic so that every malformed entry is reported with its location,
then :func:`first_error` turns pydantic's report into one :class:`PlantContractError` that names the
field the way the user wrote it (``MODEL_METADATA.mvs[1].bounds``) and says how to fix it.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationError, field_validator

from ..errors import PlantContractError


# A number must be written as a number: "100" (a string) is refused rather than read as 100.0,
# since a quoted value is usually a mistake elsewhere too (a unit pasted in, a wrong column).
Number = Annotated[float, Strict()]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class NormalizationSpec(_Strict):
    """How a channel is normalized: ``nominal_centered`` (needs ``span``), ``minmax`` or ``identity``."""

    kind: Literal["nominal_centered", "minmax", "identity"]
    span: Number | None = Field(default=None, description="half-width s of the nominal-centered map, in the channel's unit")
    lower: Number | None = Field(default=None, description="minmax lower end; defaults to the channel's lower bound")
    upper: Number | None = Field(default=None, description="minmax upper end; defaults to the channel's upper bound")


class SourceMapSpec(_Strict):
    """Model input coordinate -> physical value: ``physical = offset + scale * source``."""

    offset: Number = 0.0
    scale: Number = 1.0


class StateSpec(_Strict):
    name: str
    unit: str = ""
    scale: Number = Field(default=1.0, description="physical = scale * state as the model stores it")
    nominal: Number = Field(description="nominal physical value")
    lower: Number | None = Field(default=None, description="physical lower bound of the domain (guard)")
    upper: Number | None = Field(default=None, description="physical upper bound of the domain (guard)")
    description: str = ""


class MVSpec(_Strict):
    name: str
    unit: str = ""
    nominal: Number
    bounds: tuple[Number, Number] = Field(description="actuator bounds [lower, upper] in physical units")
    normalization: NormalizationSpec = NormalizationSpec(kind="minmax")
    description: str = ""


class CVSpec(_Strict):
    name: str
    unit: str = ""
    nominal: Number
    normalization: NormalizationSpec
    description: str = ""
    measured: bool = Field(True, description="whether the controller may read it (feedforward); an unmeasured "
                                             "disturbance is still stepped by the scenario")


class DisturbanceSpec(_Strict):
    name: str
    unit: str = ""
    nominal: Number = Field(description="nominal physical value")
    bounds: tuple[Number, Number] | None = Field(
        default=None, description="physical range; defaults to the image of source coordinates [0, 1]"
    )
    source_map: SourceMapSpec = SourceMapSpec()
    normalization: NormalizationSpec
    description: str = ""
    measured: bool = Field(True, description="whether the controller may read it (feedforward); an unmeasured "
                                             "disturbance is still stepped by the scenario")


class FunctionNames(_Strict):
    rhs: str = Field(description="name of f(t, x, u, d) -> dx/dt in the model's state basis")
    outputs: str = Field(description="name of h(t, x, u, d) -> controlled variables, physical units")


#: Each operating point adds two segments of the tuning scenario's length to every validation run
#: (the tuner's screen runs it per would-be incumbent), so their number is bounded.
MAX_OPERATING_POINTS = 10


class OperatingPointSpec(_Strict):
    """Another operating point the design is validated at (physical values; what is not named stays nominal)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    name: str = Field(min_length=1, max_length=80, description="a short name for the report ('high load')")
    setpoints: dict[str, float] = Field(default_factory=dict, description="set-point per controlled CV, physical")
    disturbances: dict[str, float] = Field(default_factory=dict, description="value per disturbance, physical")
    description: str = ""


class ControlSpec(_Strict):
    """Optional overrides of the plant-derived design settings, all times in the model's ``time_unit``."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)  # they size the simulations

    dt: float | None = Field(default=None, gt=0, description="control interval")
    rk4_substeps: int | None = Field(default=None, ge=1, le=1000, description="RK4 substeps per control interval")
    probe_horizon: float | None = Field(default=None, gt=0, description="longest open-loop probe window")
    max_horizon: float | None = Field(default=None, gt=0, description="longest closed-loop settling window")
    settling_band: float | None = Field(default=None, gt=0, lt=1, description="settling band, fraction of the step")
    pairing: dict[str, str] | None = Field(
        default=None, description="pinned pairing {cv: mv}: the pairing strategy keeps these pairs (any subset of CVs)")
    monitored_cvs: list[str] | None = Field(
        default=None, description="CVs that are measured and reported but not controlled (no loop, no set-point step)")
    setpoint_steps: dict[str, float] | None = Field(
        default=None, description="set-point step per CV in the scenario, normalized units (default 0.1)")
    kp_box: tuple[float, float] | None = Field(default=None, description="tuning box of each Kp, factors of its initial value")
    ki_box: tuple[float, float] | None = Field(default=None, description="tuning box of each Ki, factors of its initial value")
    operating_points: list[OperatingPointSpec] | None = Field(
        default=None, max_length=MAX_OPERATING_POINTS,
        description="other operating points the tuned controller is validated at: moved to from the nominal "
        "point, held, judged like a validation step")


class ModelMetadata(_Strict):
    """The whole ``MODEL_METADATA`` dict."""

    name: str
    description: str = ""
    functions: FunctionNames
    time_unit: str = "s"
    states: list[StateSpec] = Field(min_length=1)
    mvs: list[MVSpec] = Field(min_length=1)
    cvs: list[CVSpec] = Field(min_length=1)
    disturbances: list[DisturbanceSpec] = []
    constants: dict[str, Number] = {}
    symbolic: Literal["auto", "callback"] = Field(
        default="auto",
        description="'auto' traces the model with CasADi symbols; 'callback' wraps a NumPy-only model",
    )
    steady_state_tolerance: Number = Field(default=1e-6, gt=0)
    control: ControlSpec = ControlSpec()
    goals: dict[str, Any] | None = Field(
        default=None, description="design goals (autoctl.goals.DesignGoals; checked when a design starts)")

    @field_validator("states", "mvs", "cvs", "disturbances")
    @classmethod
    def _names_unique(cls, entries):
        names = [entry.name for entry in entries]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"duplicate names {duplicates}; every entry needs its own name")
        return entries


_FIXES = {
    "missing": "add this key.",
    "extra_forbidden": "remove it, or check its spelling against docs/source-model.md.",
    "float_parsing": "give a number.",
    "float_type": "give a number, without quotes (100, not \"100\").",
    "too_short": "declare at least one entry.",
}


def _dotted(loc: tuple) -> str:
    path = "MODEL_METADATA"
    for part in loc:
        path += f"[{part}]" if isinstance(part, int) else f".{part}"
    return path


def parse_metadata(raw: object) -> ModelMetadata:
    """Validate a raw ``MODEL_METADATA`` dict, raising one PlantContractError for the first problem."""
    if not isinstance(raw, dict):
        raise PlantContractError(
            "MODEL_METADATA", f"must be a dict, got {type(raw).__name__}.", "see docs/source-model.md for the format."
        )
    try:
        return ModelMetadata.model_validate(raw)
    except ValidationError as exc:
        errors = exc.errors()
        # A misspelt key shows up twice (unknown + missing); the unknown one names the typo.
        err = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
        loc = tuple(part for part in err["loc"] if part not in ("function-after",))
        fix = _FIXES.get(err["type"], "see docs/source-model.md for the expected form.")
        raise PlantContractError(_dotted(loc), err["msg"] + ".", fix) from None
