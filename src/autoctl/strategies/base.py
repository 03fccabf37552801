"""What a strategy is: one piece of a design that a backend generates or a user writes.

A :class:`Strategy` bundles everything about one piece (pairing, controller spec, scenario, or a
piece of your own): its :class:`TaskSpec` (target module, entry function, exports, the upstream
strategies it reads, its budget), the pydantic model of its result, ``validate`` (schema, then the
piece's semantic rules, re-probing the plant where a result reports evidence), its prompt template
and its offline template. The generation pipeline only loops over strategy objects; it knows no
piece by name.

A *generated* strategy's module runs in the sandbox; a *hand-written* one (a subclass that defines
:meth:`Strategy.run`) is trusted user code and runs in-process. Both results go through the same
``validate``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from typing import Any, Callable, ClassVar, Mapping, Sequence

from pydantic import BaseModel, ValidationError

from ..analysis.probes import ProbeSettings
from ..controller.spec import feedforward_names
from ..errors import ArtifactRejected, UserInputError


@dataclass(frozen=True)
class TaskSpec:
    """One generation task.

    Attributes:
        name: task identifier (``"pairing"``, ``"controller_spec"``, ``"scenario"``).
        target_module: file name of the generated module.
        entry: the function the pipeline calls in the sandbox: ``entry(ctx, *upstream results)``.
        exports: symbols the module must define at top level.
        reads: upstream tasks whose validated module and result are embedded as context, and whose
            results are passed to ``entry`` in this order.
        max_output_tokens: generation budget per attempt.
        max_attempts: attempts in all (the first plus repairs).
    """

    name: str
    target_module: str
    entry: str
    exports: tuple[str, ...]
    reads: tuple[str, ...] = ()
    max_output_tokens: int = 8000
    max_attempts: int = 6

    def __post_init__(self) -> None:
        if self.entry not in self.exports:
            raise UserInputError(f"TaskSpec({self.name}).entry", "the entry function must be one of the exports.")
        if self.max_attempts < 1:
            raise UserInputError(f"TaskSpec({self.name}).max_attempts", "must be at least 1.")
        if self.max_output_tokens < 1:
            raise UserInputError(f"TaskSpec({self.name}).max_output_tokens", "must be at least 1.")

    def with_budget(self, *, max_output_tokens: int | None = None, max_attempts: int | None = None) -> "TaskSpec":
        from dataclasses import replace

        return replace(
            self,
            max_output_tokens=self.max_output_tokens if max_output_tokens is None else max_output_tokens,
            max_attempts=self.max_attempts if max_attempts is None else max_attempts,
        )



#: Initial-gain presets: plant-derived rules (the design default), the paper's constants, SIMC from probe fits.
PRESETS = ("auto", "paper", "simc")


@dataclass(frozen=True)
class DesignOptions:
    """Choices that shape the generated artifacts (they go to the backend as task values)."""

    preset: str = "paper"
    anti_windup: str = "clamping"
    dt_control_s: float = 0.25
    rk4_substeps: int = 4
    probe_step_n: float = ProbeSettings.step_n
    probe_max_horizon_s: float = ProbeSettings.max_horizon_s
    probe_max_excursion_n: float = ProbeSettings.max_excursion_n
    scenario_step_n: float = 0.1
    settling_band_fraction: float = 0.02
    settling_initial_horizon_s: float = 50.0
    settling_max_horizon_s: float = 2000.0
    #: "setpoint" (auto) or "final_level" (the paper's rule), see analysis/settling.py.
    settling_rule: str = "final_level"
    #: T_block as a multiple of the slowest measured settling time (1 in the paper).
    t_block_factor: float = 1.0

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise UserInputError("preset", f"unknown preset {self.preset!r}.", "use 'auto', 'paper' or 'simc'.")
        if self.settling_rule not in ("setpoint", "final_level"):
            raise UserInputError("settling_rule", f"unknown rule {self.settling_rule!r}.",
                                 "use 'setpoint' or 'final_level'.")
        if self.anti_windup not in ("none", "clamping", "back_calculation"):
            raise UserInputError(
                "anti_windup", f"unknown scheme {self.anti_windup!r}.", "use 'none', 'clamping' or 'back_calculation'."
            )


def schema_error(what: str, exc: ValidationError) -> ArtifactRejected:
    """A pydantic error as repair feedback: the first five locations and messages."""
    parts = []
    for err in exc.errors()[:5]:
        loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
        parts.append(f"{loc}: {err['msg']}")
    more = f" (+{len(exc.errors()) - 5} more)" if len(exc.errors()) > 5 else ""
    return ArtifactRejected("schema", f"the returned {what} does not match its schema: " + "; ".join(parts) + more)


def reject_non_finite(what: str, result: Any) -> None:
    """Every number of a schema-valid result is finite (the schema coerces ``"inf"``/``"nan"`` strings to floats).

    Checked before any semantic rule runs, so no rule converts an infinite horizon into steps.
    """
    stack: list[tuple[str, Any]] = [("", result.model_dump() if isinstance(result, BaseModel) else result)]
    while stack:
        path, value = stack.pop()
        if isinstance(value, float) and not math.isfinite(value):
            raise ArtifactRejected("schema", f"the returned {what} has a non-finite number at "
                                   f"{path.lstrip('.') or '(top level)'} ({value}); every number must be finite.")
        if isinstance(value, dict):
            stack += [(f"{path}.{key}", item) for key, item in value.items()]
        elif isinstance(value, (list, tuple)):
            stack += [(f"{path}[{i}]", item) for i, item in enumerate(value)]


def design_values(plant, options: DesignOptions) -> dict:
    """The task values every built-in template and prompt may use (plain JSON data)."""
    from ..goals.design_stage import SEGMENT_PER_SETTLING_TIME

    return {
        "plant_name": plant.name,
        "preset": options.preset,
        "anti_windup": options.anti_windup,
        "probe_step_n": options.probe_step_n,
        "probe_max_horizon_s": options.probe_max_horizon_s,
        "probe_max_excursion_n": options.probe_max_excursion_n,
        "step_n": options.scenario_step_n,
        "band_fraction": options.settling_band_fraction,
        "max_horizon_s": options.settling_max_horizon_s,
        "initial_horizon_s": options.settling_initial_horizon_s,
        "settling_rule": options.settling_rule,
        "t_block_factor": options.t_block_factor,
        "goal_segment_factor": SEGMENT_PER_SETTLING_TIME,
        "feedforward_names": ", ".join(feedforward_names(plant)),
    }


class Strategy:
    """One piece of a design (see the module docstring).

    Subclasses set :attr:`task`, :attr:`result_model`, :attr:`prompt_template` (a Jinja2 file
    under :attr:`templates`) and optionally :attr:`offline_template` (the module the offline
    template backend renders), and override :meth:`check` for their semantic rules. Define
    :meth:`run` to make a hand-written (trusted, in-process) strategy.

    Attributes:
        task: the generation task (name, module, entry, exports, upstream reads, budget).
        result_model: the pydantic model the entry function's return value must satisfy.
        what: how repair feedback names the result ("pairing", "controller spec").
    """

    task: ClassVar[TaskSpec]
    result_model: ClassVar[type[BaseModel]]
    what: ClassVar[str] = ""
    prompt_template: ClassVar[str | None] = None
    offline_template: ClassVar[str | None] = None
    templates: ClassVar[Any] = resources.files("autoctl.strategies").joinpath("templates")

    @property
    def name(self) -> str:
        return self.task.name

    @property
    def reads(self) -> tuple[str, ...]:
        """Upstream strategies whose validated results this one receives, in argument order."""
        return self.task.reads

    @property
    def hand_written(self) -> bool:
        """True when this strategy runs its own trusted :meth:`run` instead of a generated module."""
        return type(self).run is not Strategy.run

    def run(self, ctx, *upstream: Any) -> Any:
        """Hand-written strategies override this: ``run(ctx, *upstream results as JSON data)``."""
        raise NotImplementedError(f"strategy {self.name!r} is generated, not hand-written")

    def source_text(self) -> str:
        """What identifies a hand-written strategy's code (hashed into the evidence)."""
        import inspect

        try:
            return inspect.getsource(type(self))
        except (OSError, TypeError):
            return repr(self)

    def prompt_text(self) -> str:
        """The Jinja2 source of this piece's task rules (rendered with the task values)."""
        if self.prompt_template is None:
            raise UserInputError(f"strategies[{self.name!r}]", "a generated strategy needs a prompt template.",
                                 "set prompt_template (a file under templates) or override prompt_text().")
        return self.templates.joinpath(self.prompt_template).read_text(encoding="utf-8")

    def offline_text(self) -> str | None:
        """The Jinja2 source of the module the offline template backend renders, if any."""
        if self.offline_template is None:
            return None
        return self.templates.joinpath(self.offline_template).read_text(encoding="utf-8")

    def task_values(self, plant, options: DesignOptions) -> dict:
        """Values rendered into the prompt and the offline template (JSON data)."""
        return design_values(plant, options)

    def validate(self, raw: Any, plant, upstream: Mapping[str, Any], options: DesignOptions = DesignOptions()):
        """Schema, then semantics; raises :class:`ArtifactRejected` with repair feedback."""
        try:
            result = self.result_model.model_validate(raw)
        except ValidationError as exc:
            raise schema_error(self.what or self.name, exc) from None
        reject_non_finite(self.what or self.name, result)
        return self.check(result, plant, upstream, options)

    def check(self, result, plant, upstream: Mapping[str, Any], options: DesignOptions):
        """The piece's semantic rules on a schema-valid result; returns the accepted result."""
        return result

    def with_budget(self, *, max_output_tokens: int | None = None, max_attempts: int | None = None) -> "Strategy":
        """A copy of this strategy with another token or attempt budget."""
        import copy

        clone = copy.copy(self)
        clone.task = self.task.with_budget(max_output_tokens=max_output_tokens, max_attempts=max_attempts)
        return clone

    def with_function(self, fn: Callable) -> "Strategy":
        """This strategy, answered by the trusted function ``fn(ctx, *upstream)`` instead of a backend."""
        if not callable(fn):
            raise UserInputError(f"strategies[{self.name!r}]", "must be a callable strategy function.")
        return _FunctionStrategy(self, fn)

    def __repr__(self) -> str:
        kind = "hand-written" if self.hand_written else "generated"
        return f"{type(self).__name__}(name={self.name!r}, reads={list(self.reads)}, {kind})"


class _FunctionStrategy(Strategy):
    """A built-in strategy's schema and rules, answered by a user's function (trusted, in-process)."""

    def __init__(self, inner: Strategy, fn: Callable) -> None:
        self.inner, self.fn = inner, fn
        self.task, self.result_model, self.what = inner.task, inner.result_model, inner.what

    def run(self, ctx, *upstream):
        return self.fn(ctx, *upstream)

    def source_text(self) -> str:
        import inspect

        try:
            return inspect.getsource(self.fn)
        except (OSError, TypeError):
            return repr(self.fn)

    def task_values(self, plant, options):
        return self.inner.task_values(plant, options)

    def check(self, result, plant, upstream, options):
        return self.inner.check(result, plant, upstream, options)


def ordered(strategies: Sequence[Strategy]) -> list[Strategy]:
    """Strategies in an order where every one runs after those it reads (stable otherwise).

    Raises:
        UserInputError: two strategies share a name, one reads a name nobody provides, or reads form
            a cycle.
    """
    names = [s.name for s in strategies]
    duplicated = sorted({n for n in names if names.count(n) > 1})
    if duplicated:
        raise UserInputError("strategies", f"more than one strategy is named {duplicated}.", "give each piece one strategy.")
    for s in strategies:
        missing = [r for r in s.reads if r not in names]
        if missing:
            raise UserInputError(f"strategies[{s.name!r}].task.reads", f"reads {missing}, which no strategy provides.",
                                 f"add a strategy named {missing[0]!r} or drop it from reads; strategies: {names}.")
    done: list[Strategy] = []
    pending = list(strategies)
    while pending:
        ready = next((s for s in pending if all(r in {d.name for d in done} for r in s.reads)), None)
        if ready is None:
            raise UserInputError("strategies", f"the reads of {[s.name for s in pending]} form a cycle.",
                                 "make every strategy read only pieces that do not read it back.")
        done.append(ready)
        pending.remove(ready)
    return done


def merge_strategies(defaults: Sequence[Strategy], overrides) -> list[Strategy]:
    """``defaults`` with ``overrides`` swapped in by name and new pieces added, in dependency order.

    ``overrides`` is a sequence of :class:`Strategy` objects, or (the older form) a mapping from a
    built-in piece's name to a trusted function ``fn(ctx, *upstream)``.
    """
    by_name = {s.name: s for s in defaults}
    if overrides is None:
        return ordered(list(defaults))
    if isinstance(overrides, Mapping):
        unknown = sorted(set(overrides) - set(by_name))
        if unknown:
            raise UserInputError("strategies", f"unknown task names {unknown}.", f"use {list(by_name)}.")
        items = [by_name[name].with_function(fn) for name, fn in overrides.items()]
    elif isinstance(overrides, Strategy):
        items = [overrides]
    elif isinstance(overrides, Sequence) and not isinstance(overrides, str):
        items = list(overrides)
    else:
        raise UserInputError("strategies", f"expected a list of Strategy objects, got {type(overrides).__name__}.",
                             "pass strategies=[MyPairing(), ...].")
    result = list(defaults)
    for i, item in enumerate(items):
        if not isinstance(item, Strategy):
            raise UserInputError(f"strategies[{i}]", f"expected a Strategy object, got {type(item).__name__}.",
                                 "subclass autoctl.strategies.Strategy (or a built-in such as PairingStrategy).")
    names = [item.name for item in items]
    duplicated = sorted({n for n in names if names.count(n) > 1})
    if duplicated:
        raise UserInputError("strategies", f"more than one strategy is named {duplicated}.", "give each piece one strategy.")
    for item in items:
        names = [s.name for s in result]
        if item.name in names:
            result[names.index(item.name)] = item
        else:
            result.append(item)
    return ordered(result)
