"""The plant as it crosses into the sandbox: one typed model on each side of the boundary.

The parent builds a :class:`PlantTransport` (what the design's strategies need to rebuild the plant
and their context: the model file it names, the contract as data, the control interval, the goals);
:meth:`PlantTransport.to_child` turns it into the :class:`ChildPlant` the child receives as JSON,
reading the model's text itself from the one file it names (so the child never reads a path); and
the child builds its strategy context from a :class:`ChildPlant` it validates again
(:func:`autoctl.strategies.context.make_context`). Both models refuse unknown fields, non-finite
numbers and wrong types by name, so a key spelt wrong on either side is an error, not a default.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from ..errors import SandboxUnavailable, UserInputError


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


class PlantTransport(_Strict):
    """What the parent sends to rebuild the plant in the sandbox (``context_spec`` of a sandbox job)."""

    plant_path: str = Field(description="the model file the parent loaded the plant from")
    plant_description: dict[str, Any] | None = Field(
        None, description="the contract as data (autoctl.plant.description); the file is then not executed again")
    dt_control_s: float = Field(0.25, gt=0, description="control interval of the strategies' context")
    rk4_substeps: int = Field(4, ge=1, description="RK4 substeps per control interval")
    solve_steady_state: bool = Field(False, description="solve the nominal steady state when the file is loaded")
    design_goals: dict[str, Any] | None = Field(None, description="the goals as JSON data (ctx.design_goals)")

    @field_validator("plant_path", mode="before")
    @classmethod
    def _path_text(cls, value):
        return str(value) if isinstance(value, Path) else value

    @model_validator(mode="after")
    def _json_data(self):
        for name in ("plant_description", "design_goals"):
            try:
                json.dumps(getattr(self, name), allow_nan=False)
            except (TypeError, ValueError) as error:
                raise ValueError(f"{name} must be finite JSON data to cross into the sandbox: {error}") from None
        return self

    @classmethod
    def parse(cls, spec: "PlantTransport | dict[str, Any]") -> "PlantTransport":
        """``spec`` as a transport; a :class:`~autoctl.errors.UserInputError` naming the field otherwise."""
        if isinstance(spec, cls):
            return spec
        try:
            return cls.model_validate(dict(spec), strict=False)
        except ValidationError as error:
            first = error.errors()[0]
            where = ".".join(str(p) for p in first["loc"]) or "context_spec"
            raise UserInputError(f"context_spec.{where}", first["msg"],
                                 f"pass the fields {', '.join(cls.model_fields)} (only plant_path is required).") \
                from None

    def to_child(self) -> "ChildPlant":
        """The child's plant: the description, or the text of the file the parent names (read here)."""
        common = dict(dt_control_s=self.dt_control_s, rk4_substeps=self.rk4_substeps,
                      solve_steady_state=self.solve_steady_state, design_goals=self.design_goals)
        if self.plant_description is not None:
            return ChildPlant(description=self.plant_description, **common)
        path = Path(self.plant_path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as error:
            raise SandboxUnavailable(f"cannot read the plant file {path} for the sandbox: {error.strerror}") from None
        return ChildPlant(source=text, filename=path.name, **common)


class ChildPlant(_Strict):
    """What the child receives (JSON): the contract as data, or a model file's text and name."""

    description: dict[str, Any] | None = None
    source: str | None = None
    filename: str | None = None
    dt_control_s: float = Field(0.25, gt=0)
    rk4_substeps: int = Field(4, ge=1)
    solve_steady_state: bool = False
    design_goals: dict[str, Any] | None = None

    @model_validator(mode="after")
    def _one_form(self):
        if (self.description is None) == (self.source is None) or (self.source is not None and not self.filename):
            raise ValueError("a child plant is either a description or a source text with its filename")
        return self
