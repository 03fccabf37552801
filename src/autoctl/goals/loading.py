"""Reading design goals from where a user writes them, with errors that name the field.

Three sources, one schema (:class:`~autoctl.goals.spec.DesignGoals`):

* the ``goals`` section of ``MODEL_METADATA`` (field names ``MODEL_METADATA.goals...``);
* a TOML or JSON file (``autoctl design --goals FILE``; fields named ``FILE:...``);
* ``design(goals=...)``: a :class:`DesignGoals`, a dict, or a path.

Names of CVs, MVs and disturbances are checked against the plant, so a typo is caught before any
simulation runs.
"""

from __future__ import annotations

import json
import tomllib
from collections.abc import Mapping
from pathlib import Path

from pydantic import ValidationError

from ..errors import GoalsError
from .spec import DesignGoals

_FIXES = {
    "extra_forbidden": "remove it, or check its spelling against docs/source-model.md (Design goals).",
    "greater_than": "give a larger value.",
    "greater_than_equal": "give a larger value.",
    "less_than": "give a smaller value.",
    "float_parsing": "give a number.",
    "float_type": "give a number.",
    "dict_type": "give a table (TOML) / object (JSON) keyed by channel name.",
}


def _dotted(prefix: str, loc: tuple) -> str:
    path = prefix
    for part in loc:
        path += f"[{part}]" if isinstance(part, int) else f".{part}"
    return path


def parse_goals(raw: object, *, where: str = "goals") -> DesignGoals:
    """Validate a goals mapping; the first problem becomes one :class:`GoalsError` naming its field."""
    if isinstance(raw, DesignGoals):
        return raw
    if not isinstance(raw, Mapping):
        raise GoalsError(where, f"must be a mapping of goals, got {type(raw).__name__}.",
                         "see docs/source-model.md (Design goals) for the format.")
    try:
        return DesignGoals.model_validate(dict(raw))
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = tuple(p for p in err["loc"] if p not in ("function-after",))
        msg = err["msg"].removeprefix("Value error, ")
        raise GoalsError(_dotted(where, loc), msg + ".",
                         _FIXES.get(err["type"], "see docs/source-model.md (Design goals).")) from None


def read_goals_file(path: str | Path) -> DesignGoals:
    """A goals file: ``.toml`` or ``.json``."""
    file = Path(path).expanduser()
    if not file.is_file():
        raise GoalsError("goals", f"no such file: {file}.", "pass the path of a .toml or .json goals file.")
    text = file.read_text(encoding="utf-8")
    suffix = file.suffix.lower()
    try:
        if suffix == ".toml":
            raw = tomllib.loads(text)
        elif suffix == ".json":
            raw = json.loads(text)
        else:
            raise GoalsError(str(file), f"unknown goals file type {suffix!r}.", "use a .toml or .json file.")
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise GoalsError(str(file), f"is not valid {suffix[1:].upper()}: {exc}.") from None
    return parse_goals(raw, where=f"{file.name}:goals")


def resolve_goals(source, plant) -> DesignGoals | None:
    """The goals of a design: ``source`` (object, mapping or path) or else the model's own section.

    Returns ``None`` when neither gives any goal. Channel names are checked against ``plant``.
    """
    if source is None:
        section = getattr(plant, "goals", None)
        if not section:
            return None
        goals, where = parse_goals(section, where="MODEL_METADATA.goals"), "MODEL_METADATA.goals"
    elif isinstance(source, (str, Path)):
        goals, where = read_goals_file(source), f"{Path(source).name}:goals"
    else:
        goals, where = parse_goals(source, where="design(goals=...)"), "design(goals=...)"
    check_names(goals, plant, where)
    return None if goals.is_empty else goals


def check_names(goals: DesignGoals, plant, where: str = "goals") -> None:
    """Every CV, MV and disturbance a goal names must exist in ``plant``."""
    cvs = [c.name for c in plant.cvs]
    mvs = [c.name for c in plant.mvs]
    dists = [c.name for c in plant.disturbances]
    for name in goals.cvs:
        if name not in cvs:
            raise GoalsError(f"{where}.cvs.{name}", f"{name!r} is not a CV of {plant.name}.", f"use one of {cvs}.")
    for name in goals.mvs:
        if name not in mvs:
            raise GoalsError(f"{where}.mvs.{name}", f"{name!r} is not an MV of {plant.name}.", f"use one of {mvs}.")
    entries = ([("all_cvs", goals.all_cvs)] if goals.all_cvs else []) + [(f"cvs.{k}", v) for k, v in goals.cvs.items()]
    for label, cv_goals in entries:
        for dist in cv_goals.disturbances:
            if dist not in dists:
                raise GoalsError(f"{where}.{label}.disturbances.{dist}",
                                 f"{dist!r} is not a measured disturbance of {plant.name}.",
                                 f"use one of {dists}." if dists else "this plant has no measured disturbances.")
