"""The campaign spec: which designs to run, read from TOML or built in Python, checked up front.

A campaign names plants (files or globs), factor levels (preset, backend, seed, budget, goals file,
operating point) and an output folder. It expands into one :class:`DesignTask` per design: the
Cartesian product of the factor levels, or the explicit ``designs`` list. Everything that can be
checked before a single design starts is checked by :meth:`Campaign.expand`: missing plant files,
empty globs, unknown presets and backends, operating-point channels a plant does not have, a goals
file that does not exist. Each problem is a :class:`~autoctl.errors.UserInputError` naming the
field (``campaign.toml: operating_points[1].nominal.m_out``) and the fix.

    >>> campaign = Campaign(plants=["examples/*/*_model.py"], presets=["paper", "simc"],
    ...                     seeds=[0, 1, 2], out="runs/study")           # doctest: +SKIP
    >>> tasks = campaign.expand()                                        # doctest: +SKIP
"""

from __future__ import annotations

import glob
import hashlib
import itertools
import json
import re
import tomllib
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, field_validator, model_validator

from ..errors import UserInputError

#: design() options the campaign sets itself: the factors, the run folder and its resume, and what
#: cannot travel to a worker in a TOML file (callables, strategy objects). Every other design()
#: option may be fixed under ``design_options`` and is validated by design()'s own configuration.
CAMPAIGN_OWNED_OPTIONS = ("out_dir", "preset", "seed", "budget", "resume", "progress", "strategies", "cache_dir")


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _as_list(value):
    """Let a factor with one level be written as a scalar (``seeds = 0``)."""
    return value if isinstance(value, (list, tuple)) else [value]


class OperatingPoint(_Model):
    """Nominal MV/disturbance values (physical units) that replace the model's, by channel name.

    ``plants`` limits the point to some plants (model names or file stems); empty means every plant.
    The state and CV nominals are solved again at the new inputs (``solve_steady_state``).
    """

    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$")
    nominal: dict[str, float] = Field(default_factory=dict)
    plants: list[str] = Field(default_factory=list)


class LLMLimits(_Model):
    """Campaign-wide limits on requests to LLM backends, shared by every worker."""

    max_concurrent: int = Field(default=4, ge=1, description="requests in flight at once, whole campaign")
    requests_per_minute: float | None = Field(default=60.0, gt=0, description="None: no rate limit")


class DesignEntry(_Model):
    """One design of an explicit list; unset fields take the single-level defaults."""

    plant: str
    preset: str = "paper"
    backend: str = "template"
    seed: int = Field(default=0, ge=0)
    budget: int | None = Field(default=None, ge=2)
    goals: str | None = None
    operating_point: str = "nominal"


class DesignTask(_Model):
    """One fully resolved design of a campaign: what a worker needs to run it.

    Paths are absolute, so a worker on another host finds them when the folders are shared
    under the same path (docs/campaigns.md).
    """

    plant_path: str
    plant_name: str
    preset: str
    backend: str
    seed: int
    budget: int | None
    goals_path: str | None
    goals_sha256: str | None
    operating_point: str
    nominal_overrides: dict[str, float]
    design_options: dict[str, Any]

    @property
    def task_sha256(self) -> str:
        """Identity of everything that shapes the design (a changed factor is a different design)."""
        return hashlib.sha256(self.model_dump_json().encode()).hexdigest()

    @property
    def design_id(self) -> str:
        """Readable, unique folder name: ``<plant>-<op>-<preset>-<backend>-s<seed>-b<budget>-<hash>``."""
        backend = re.sub(r"[^A-Za-z0-9]+", "_", self.backend).strip("_")
        goals = f"-g_{Path(self.goals_path).stem}" if self.goals_path else ""
        budget = "default" if self.budget is None else str(self.budget)
        return (f"{self.plant_name}-{self.operating_point}-{self.preset}-{backend}-s{self.seed}-b{budget}{goals}"
                f"-{self.task_sha256[:8]}")

    def factors(self) -> dict[str, Any]:
        """The factor levels of this design, as the columns of the campaign table."""
        return {"plant": self.plant_name, "operating_point": self.operating_point, "preset": self.preset,
                "backend": self.backend, "seed": self.seed, "budget": self.budget,
                "goals": Path(self.goals_path).name if self.goals_path else None}


class Campaign(_Model):
    """A set of designs: the Cartesian product of the factor levels, or an explicit list.

    Args:
        out: the campaign folder (one run folder per design under ``designs/``, the table, the report).
        plants: source-model files or glob patterns (relative to ``base_dir``).
        presets, backends, seeds, budgets, goals, operating_points: factor levels; a scalar is one level.
            ``budgets`` may hold ``None`` (design()'s default); ``goals`` holds goals-file paths or ``None``.
        designs: an explicit list instead of the product (then leave the factor lists unset).
        design_options: design() options fixed for every design (``n_mesh``, ``jit``, ...).
        llm: campaign-wide concurrency and rate limit of LLM requests.
        name: a label for the report.
        base_dir: folder that relative paths are read against (the TOML file's folder; default cwd).
    """

    name: str = "campaign"
    out: str
    plants: list[str] = Field(default_factory=list)
    presets: list[str] = Field(default_factory=lambda: ["paper"])
    backends: list[str] = Field(default_factory=lambda: ["template"])
    seeds: list[int] = Field(default_factory=lambda: [0])
    budgets: list[int | None] = Field(default_factory=lambda: [None])
    goals: list[str | None] = Field(default_factory=lambda: [None])
    operating_points: list[OperatingPoint] = Field(default_factory=lambda: [OperatingPoint(name="nominal")])
    designs: list[DesignEntry] | None = None
    design_options: dict[str, Any] = Field(default_factory=dict)
    llm: LLMLimits = Field(default_factory=LLMLimits)
    base_dir: str = "."
    _source: str = PrivateAttr(default="Campaign")

    _factor_validator = field_validator("plants", "presets", "backends", "seeds", "budgets", "goals",
                                        "operating_points", mode="before")(_as_list)

    @field_validator("seeds")
    @classmethod
    def _seeds_non_negative(cls, seeds):
        if any(s < 0 for s in seeds):
            raise ValueError("seeds must be non-negative integers")
        return seeds

    @field_validator("budgets")
    @classmethod
    def _budgets_positive(cls, budgets):
        if any(b is not None and b < 2 for b in budgets):
            raise ValueError("a budget is a number of evaluations (an integer >= 2) or omitted for the default")
        return budgets

    @field_validator("design_options")
    @classmethod
    def _known_design_options(cls, options):
        owned = sorted(set(options) & set(CAMPAIGN_OWNED_OPTIONS))
        if owned:
            raise ValueError(f"{owned} are set by the campaign, not under design_options (preset, seed, budget, "
                             "backend and goals are factors; each design gets its own run folder and cache)")
        if "api_key" in dict(options.get("backend_options") or {}):
            # campaign.json, every design's task and marker record the options: no secrets there
            raise ValueError("backend_options.api_key would be written into campaign.json and every run folder; "
                             "set api_key_env = 'NAME_OF_THE_VARIABLE' and export it where the workers start")
        return options

    @model_validator(mode="after")
    def _product_or_list(self):
        if self.designs is not None:
            product_fields = {"plants", "presets", "backends", "seeds", "budgets", "goals"} & self.model_fields_set
            if product_fields:
                raise ValueError(f"give either the factor lists or an explicit 'designs' list, not both "
                                 f"(also set: {', '.join(sorted(product_fields))})")
        elif not self.plants:
            raise ValueError("name at least one plant file or glob in 'plants' (or give a 'designs' list)")
        names = [op.name for op in self.operating_points]
        if len(set(names)) != len(names):
            raise ValueError(f"operating point names must be unique, got {names}")
        return self

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except ValidationError as exc:
            raise _named_error(exc, "Campaign") from None

    @property
    def out_dir(self) -> Path:
        return _resolve(self.base_dir, self.out)

    # -- expansion -------------------------------------------------------------------------------
    def expand(self) -> list[DesignTask]:
        """All designs, validated: plants exist and load, levels are known, overrides fit the plants.

        Raises:
            UserInputError: naming the first offending field (``FILE: field``) and how to fix it.
        """
        try:
            return self._expand()
        except UserInputError as exc:
            raise UserInputError(f"{self._source}: {exc.field}", exc.problem, exc.fix) from None

    def _expand(self) -> list[DesignTask]:
        if self.designs is not None:
            entries = [(i, e) for i, e in enumerate(self.designs)]
        else:
            plant_paths = [p for i, pattern in enumerate(self.plants) for p in self._plant_files(i, pattern)]
            entries = [(None, DesignEntry(plant=str(p), preset=pr, backend=b, seed=s, budget=bu, goals=g,
                                          operating_point=op.name))
                       for p, pr, b, s, bu, g, op in itertools.product(
                           plant_paths, self.presets, self.backends, self.seeds, self.budgets, self.goals,
                           self.operating_points)]
        _check_levels(self)
        ops = {op.name: op for op in self.operating_points}
        plants: dict[str, Any] = {}
        tasks: list[DesignTask] = []
        for index, entry in entries:
            where = "plants" if index is None else f"designs[{index}]"
            path = _resolve(self.base_dir, entry.plant)
            if str(path) not in plants:
                plants[str(path)] = _load_metadata(f"{where}.plant", path)
            meta = plants[str(path)]
            if entry.operating_point not in ops:
                raise UserInputError(f"{where}.operating_point", f"unknown operating point {entry.operating_point!r}.",
                                     f"define it under [[operating_points]] (known: {sorted(ops)}).")
            op = ops[entry.operating_point]
            if op.plants and meta.name not in op.plants and path.stem not in op.plants:
                if index is not None:
                    raise UserInputError(f"{where}.operating_point", f"operating point {op.name!r} is limited to "
                                         f"plants {op.plants}, not {meta.name!r}.", "add the plant to its 'plants'.")
                continue  # a product only pairs a plant with the operating points meant for it
            _check_overrides(op, meta, [o.name for o in self.operating_points].index(op.name))
            if index is not None:
                _check_levels(self, entry, where)
            _check_design_options(self, entry, len(meta.cvs), where if index is not None else None)
            goals_path = _resolve(self.base_dir, entry.goals) if entry.goals else None
            tasks.append(DesignTask(
                plant_path=str(path), plant_name=meta.name, preset=entry.preset, backend=entry.backend,
                seed=entry.seed, budget=entry.budget, goals_path=str(goals_path) if goals_path else None,
                goals_sha256=_goals_sha256(where, goals_path) if goals_path else None,
                operating_point=op.name, nominal_overrides=dict(op.nominal),
                design_options=dict(self.design_options)))
        for plant_path in plants:
            if not any(t.plant_path == plant_path for t in tasks):
                raise UserInputError("operating_points", f"no operating point applies to {plant_path}.",
                                     "add one without 'plants' (e.g. {name = 'nominal'}) or list the plant in one.")
        if not tasks:
            raise UserInputError("operating_points", "no plant has an operating point that applies to it.",
                                 "add an operating point without 'plants', e.g. {name = 'nominal'}.")
        ids = [t.design_id for t in tasks]
        duplicates = sorted({i for i in ids if ids.count(i) > 1})
        if duplicates:
            raise UserInputError("designs", f"the same design appears twice: {duplicates[0]}.", "remove the repeat.")
        return tasks

    def _plant_files(self, index: int, pattern: str) -> list[Path]:
        full = _resolve(self.base_dir, pattern)
        if glob.has_magic(pattern):
            found = sorted(Path(p) for p in glob.glob(str(full), recursive=True) if Path(p).is_file())
            if not found:
                raise UserInputError(f"plants[{index}]", f"the pattern {pattern!r} matches no file (looked in "
                                     f"{Path(self.base_dir).resolve()}).", "check the pattern; paths are relative "
                                     "to the campaign file's folder.")
            return found
        if not full.is_file():
            raise UserInputError(f"plants[{index}]", f"no such file: {full}.",
                                 "give the path of a source-model .py file (relative to the campaign file's folder).")
        return [full]


def _resolve(base_dir: str | Path, path: str | Path) -> Path:
    p = Path(path).expanduser()
    return (p if p.is_absolute() else Path(base_dir) / p).resolve()


def _check_levels(campaign: Campaign, entry: DesignEntry | None = None, where: str = "") -> None:
    """Presets and backends are checked by the library's own code, so a new one is known at once."""
    from ..backends.registry import resolve_backend
    from .design_config import check_design_config

    presets = [(f"{where}.preset", entry.preset)] if entry else [(f"presets[{i}]", p) for i, p in enumerate(campaign.presets)]
    backends = [(f"{where}.backend", entry.backend)] if entry else [(f"backends[{i}]", b) for i, b in enumerate(campaign.backends)]
    for field, preset in presets:
        try:
            check_design_config({"preset": preset})
        except UserInputError as exc:
            raise UserInputError(field, exc.problem, exc.fix) from None
    options = dict(campaign.design_options.get("backend_options") or {})
    for field, backend in backends:
        try:
            resolve_backend(backend, **options)
        except UserInputError as exc:
            raise UserInputError(field, exc.problem, exc.fix) from None
    if entry is None:
        for i, goals in enumerate(campaign.goals):
            if goals is not None:
                _goals_sha256(f"goals[{i}]", _resolve(campaign.base_dir, goals))


def _check_design_options(campaign: Campaign, entry: DesignEntry, n_loops: int, where: str | None) -> None:
    """design()'s own validation of the options every design gets, the budget against the loop count."""
    from .design_config import check_design_config

    options = {**campaign.design_options, "preset": entry.preset, "seed": entry.seed}
    if entry.budget is not None:
        options["budget"] = entry.budget
    try:
        check_design_config(options, n_loops=n_loops)
    except UserInputError as exc:
        # design()'s names read "budget", "budget (--budget)", "design(n_mesh_=...)", "tuning_options.x"
        match = re.match(r"(?:design\()?([A-Za-z_]\w*)", exc.field)
        head = match.group(1) if match else exc.field
        if head in ("budget", "preset", "seed"):
            field = f"{where}.{head}" if where else {"budget": f"budgets[{campaign.budgets.index(entry.budget)}]",
                                                      "preset": f"presets[{campaign.presets.index(entry.preset)}]",
                                                      "seed": f"seeds[{campaign.seeds.index(entry.seed)}]"}[head]
        else:
            rest = exc.field.split(" (")[0].removeprefix("design(").rstrip("=.)")
            field = f"design_options.{rest}"
        raise UserInputError(field, exc.problem, exc.fix) from None


def _load_metadata(field: str, path: Path):
    """Load the plant once, up front: a broken model fails here, naming itself, not on a worker."""
    from ..plant.adapter import load_plant

    try:
        return load_plant(path)
    except UserInputError as exc:
        raise UserInputError(field, f"{path}: {exc}", "fix the model (docs/source-model.md).") from None


def _check_overrides(op: OperatingPoint, meta, index: int) -> None:
    channels = {c.name: c for c in list(meta.mvs) + list(meta.disturbances)}
    for name, value in op.nominal.items():
        field = f"operating_points[{index}].nominal.{name}"
        if name not in channels:
            raise UserInputError(field, f"{meta.name} has no MV or disturbance {name!r}.",
                                 f"use one of {sorted(channels)} (CV and state nominals are solved, not set).")
        lower, upper = channels[name].lower, channels[name].upper
        if (lower is not None and value < lower) or (upper is not None and value > upper):
            raise UserInputError(field, f"{value!r} lies outside {name}'s bounds [{lower}, {upper}].",
                                 "choose a nominal value within the bounds.")


def _goals_sha256(field: str, path: Path) -> str:
    if not path.is_file():
        raise UserInputError(field, f"no such goals file: {path}.", "give an existing file (relative to the campaign file).")
    return hashlib.sha256(path.read_bytes()).hexdigest()


def load_campaign(path: str | Path) -> Campaign:
    """Read a campaign TOML file (docs/campaigns.md); relative paths are read against its folder.

    Raises:
        UserInputError: the file is missing, is not TOML, or a field is wrong (named as ``FILE: field``).
    """
    path = Path(path)
    if not path.is_file():
        raise UserInputError("campaign", f"no such campaign file: {path}.", "pass the path of a .toml campaign spec.")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise UserInputError(str(path), f"is not valid TOML: {exc}.") from None
    raw.setdefault("base_dir", str(path.resolve().parent))
    return campaign_from_mapping(raw, source=str(path))


def campaign_from_mapping(raw: dict[str, Any], source: str = "campaign") -> Campaign:
    """Validate a campaign given as a mapping; pydantic's errors become one named UserInputError."""
    if not isinstance(raw, dict):
        raise UserInputError(source, f"must be a table of fields, got {type(raw).__name__}.")
    try:
        campaign = Campaign(**raw)
    except UserInputError as exc:  # named "Campaign: field" by __init__; name the file instead
        raise UserInputError(f"{source}: {exc.field.removeprefix('Campaign: ')}", exc.problem, exc.fix) from None
    campaign._source = source
    return campaign


def _named_error(exc: ValidationError, source: str) -> UserInputError:
    err = exc.errors()[0]
    loc = ".".join(str(p) for p in err["loc"]) or "campaign"
    fix = {"extra_forbidden": "remove it, or check its spelling (docs/campaigns.md lists the fields).",
           "missing": "add it."}.get(err["type"], "see docs/campaigns.md.")
    return UserInputError(f"{source}: {loc}", err["msg"].removeprefix("Value error, ") + ".", fix)


def campaign_json(campaign: Campaign, tasks: list[DesignTask]) -> str:
    """The resolved campaign as written to ``campaign.json`` (the spec and every design's factors)."""
    return json.dumps({"spec": campaign.model_dump(mode="json"),
                       "designs": [{"design_id": t.design_id, **t.model_dump(mode="json")} for t in tasks]}, indent=1)
