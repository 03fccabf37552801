"""Every option of a design, in one validated model shared by :func:`~autoctl.design` and the CLI.

Each default is written here once; the CLI reads its defaults from this model, and
``design(**options)`` builds it, so a bad value is refused before any work starts, with the
option and the fix named.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any, Callable, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictBool, StrictFloat, StrictInt, ValidationError, field_validator

from ..errors import UserInputError
from ..strategies.base import DesignOptions
from ..strategies.controller_spec import PAPER_KI, PAPER_KP
from ..tuning.box import PAPER_KI_FACTORS, PAPER_KP_FACTORS
from ..tuning.schedule import TuningConfig, batch_settings

#: The CLI flag of each option that has one, so an error names what the user typed in either form.
CLI_FLAGS = {"out_dir": "--out", "preset": "--preset", "seed": "--seed", "budget": "--budget", "n_mesh": "--n-mesh",
             "anti_windup": "--anti-windup", "jit": "--no-jit", "cache_dir": "--no-cache", "resume": "--fresh"}


def option_name(name: str) -> str:
    """``budget (--budget)`` for an option with a CLI flag, the bare name otherwise."""
    return f"{name} ({CLI_FLAGS[name]})" if name in CLI_FLAGS else name


#: BO evaluations when no budget is given: the paper's 40 EI iterations.
DEFAULT_BO_EVALUATIONS = TuningConfig.n_bo_evaluations


class DesignConfig(BaseModel):
    """The options of one design run (each field's description says how it is used)."""

    model_config = ConfigDict(extra="forbid", frozen=True, arbitrary_types_allowed=True)

    out_dir: Path | None = Field(None, description="run folder (default autoctl-runs/<plant name>)")
    preset: Literal["auto", "paper", "simc"] = Field(
        "auto", description="auto: time scales, initial gains (SIMC / unstable-process rules, detuned until the "
        "linearized loop is stable) and settling against the set-point, all from the plant; paper: the paper's "
        f"Kp = {PAPER_KP:g}, Ki = {PAPER_KI:g} per loop, fixed time scales and final-level settling; simc: "
        "plant time scales and SIMC from probe fits")
    seed: StrictInt = Field(0, ge=0, description="tuning seed (the same inputs and seed repeat the run exactly)")
    budget: StrictInt | None = Field(
        None, ge=1, le=5000, description=f"total tuning evaluations (default: the fixed design points + "
        f"{DEFAULT_BO_EVALUATIONS} BO, 55 for two loops)")
    n_mesh: StrictInt = Field(TuningConfig.n_mesh, ge=0, le=1000, description="startup-mesh size")
    q: StrictInt = Field(TuningConfig.q, ge=1, le=64, description="BO batch size")
    anti_windup: Literal["clamping", "back_calculation", "none"] = Field(
        DesignOptions.anti_windup, description="anti-windup scheme ('none' is the paper's controller)")
    jit: StrictBool = Field(True, description="compile the closed loop with CasADi's JIT (needs gcc)")
    cache_dir: Path | Literal[False] | None = Field(
        None, description="artifact cache (default <out_dir>/cache); False disables it")
    strategies: Any = Field(
        None, description="Strategy objects replacing built-in pieces by name or adding pieces "
        "(or trusted functions by piece name)")
    backend_options: dict[str, Any] = Field(default_factory=dict, description="keyword options for the backend")
    dt_control_s: StrictFloat | None = Field(
        None, gt=0, allow_inf_nan=False, description="control interval in the model's time unit "
        "(default: from the plant; 0.25 with preset 'paper'; also MODEL_METADATA.control.dt)")
    rk4_substeps: StrictInt | None = Field(
        None, ge=1, le=1000, description="RK4 substeps per control interval (default: from the plant's fastest mode; 4 with "
        "'paper')")
    max_horizon: float | None = Field(
        None, gt=0, allow_inf_nan=False, description="longest closed-loop settling window in the model's time unit "
        "(default: 200 x the slowest relevant time constant; 2000 with 'paper')")
    probe_horizon: float | None = Field(
        None, gt=0, allow_inf_nan=False, description="longest open-loop probe window in the model's time unit")
    settling_band: float | None = Field(
        None, gt=0, lt=1, allow_inf_nan=False, description="settling band as a fraction of the set-point step (default 0.02)")
    kp_factors: tuple[StrictFloat, StrictFloat] | None = Field(
        None, description=f"local box of every Kp, as (low, high) factors of its initial value (default "
        f"{PAPER_KP_FACTORS})")
    ki_factors: tuple[StrictFloat, StrictFloat] | None = Field(
        None, description=f"local box of every Ki, as (low, high) factors of its initial value (default "
        f"{PAPER_KI_FACTORS})")
    tuning_options: dict[str, Any] = Field(default_factory=dict, description="further TuningConfig fields")
    resume: StrictBool = Field(True, description="continue an interrupted run in out_dir")
    progress: Callable | None = Field(None, description="f(record, total), called after every evaluation")
    sandbox_timeout_s: StrictFloat = Field(
        120.0, gt=0, le=3600, allow_inf_nan=False, description="time limit of each sandboxed strategy run [s]")
    solve_steady_state: StrictBool = Field(
        False, description="solve for the nominal steady state when loading a path")
    allow_weak_sandbox: StrictBool = Field(
        False, description="run an LLM's (any non-template backend's) generated code even where this host "
        "cannot isolate it fully (no bubblewrap, user namespaces or seccomp); see docs/threat-model.md")
    trust_region: StrictBool | dict[str, Any] | None = Field(
        None, description="move the tuning box when the best gains lie on a face: None = on except for the "
        "paper preset (which keeps the paper's box), False, True, or TrustRegionConfig fields")
    margin_requirements: dict[str, float] | None = Field(
        None, description="minimum margins as MarginRequirements fields (default PM >= 30 deg, GM >= 2, Ms <= 2)")
    penalize_fragile: StrictBool | None = Field(
        None, description="penalize candidates below the minimum margins like failed runs (None: the auto preset only)")
    penalize_validation_failures: StrictBool | None = Field(
        None, description="penalize candidates that are unstable or oscillate on a validation step (a set-point "
        "or disturbance step 3x the scenario's, both ways) on which the initial controller does not, like failed "
        "runs (None: the auto preset without goals); every design is judged on those steps either way")
    goals: Any = Field(
        None, description="design goals: a DesignGoals, a dict or a .toml/.json path (default: MODEL_METADATA "
        "goals); the tuner then minimizes J subject to every goal and the result has per-goal verdicts")
    frequency_analyzer: Callable | None = Field(
        None, description="f(plant, spec, dt_control_s) -> (theta -> FrequencyFigures) for frequency-domain "
        "goals (default: autoctl.analysis.robustness)")

    @field_validator("kp_factors", "ki_factors")
    @classmethod
    def _factors_ordered(cls, value):
        if value is not None and not (0 < value[0] < value[1]):
            raise ValueError("must be (low, high) with 0 < low < high")
        return value

    @field_validator("out_dir", mode="before")
    @classmethod
    def _out_dir_not_empty(cls, value):
        # Path("") is ".", which would quietly write into the current folder.
        if isinstance(value, str) and not value.strip():
            raise ValueError("is empty; name a folder, e.g. --out runs/my_plant")
        return value

    @field_validator("strategies")
    @classmethod
    def _strategies_fit_together(cls, value):
        from ..strategies import default_strategies, merge_strategies

        merge_strategies(default_strategies(), value)  # names, reads, cycles: refused now, not mid-run
        return value

    @field_validator("trust_region")
    @classmethod
    def _trust_region_settings(cls, value):
        from .assessment import resolve_trust_region

        resolve_trust_region(value, "auto")  # unknown or out-of-range settings refused now
        return value

    @field_validator("margin_requirements")
    @classmethod
    def _margin_settings(cls, value):
        from .assessment import resolve_margin_requirements

        resolve_margin_requirements(value)
        return value

    @classmethod
    def from_options(cls, options: dict[str, Any]) -> "DesignConfig":
        """Validate ``design(**options)``; a problem is one :class:`UserInputError` naming the option."""
        unknown = sorted(set(options) - set(cls.model_fields))
        if unknown:
            raise UserInputError(f"design({unknown[0]}=...)", f"unknown option(s) {unknown}.",
                                 f"valid options: {', '.join(cls.model_fields)}.")
        try:
            config = cls(**options)
        except ValidationError as exc:
            err = exc.errors()[0]
            name = str(err["loc"][0]) if err["loc"] else "options"
            where = ".".join([option_name(name), *map(str, err["loc"][1:])]) if err["loc"] else "options"
            about = cls.model_fields[name].description if name in cls.model_fields else None
            raise UserInputError(where, f"{err['msg'].removeprefix('Value error, ')} (got {err.get('input')!r}).",
                                 f"{name} is the {about}." if about else None) from None
        # tuning_options checked now; the budget once the plant's number of gains is known (stages.load,
        # before any work), so its message counts the seed points that plant really has.
        config.tuning_config(dim=0, budget_floor=False)
        return config

    def tuning_config(self, dim: int, *, constrained: bool = False, budget_floor: bool = True) -> TuningConfig:
        """The tuner's settings for ``dim`` parameters, the budget split into design points and BO.

        The fixed design points are counted by :meth:`TuningConfig.n_design`, so ``include_initial``
        and ``seed_points`` in ``tuning_options`` change the split as they change the schedule.
        """
        extra = dict(self.tuning_options)
        if self.budget is not None and "n_bo_evaluations" in extra:
            raise UserInputError("tuning_options.n_bo_evaluations", "is set together with budget.",
                                 "set the budget (total evaluations) or n_bo_evaluations, not both.")
        # The auto preset proposes a batch per BO round (schedule.batch_settings); the paper preset keeps
        # the paper's one-at-a-time schedule. Tuning to goals (``constrained``) keeps one candidate per
        # round too -- the one measured constrained batch found a 2.5x worse J, and q = 4 met fewer goals
        # on the SISO goal suite -- with the batch settings' lighter fits and acquisition (goals met as
        # often, J alike, 10 % less CPU; docs/benchmarks.md). A q or tuning option the user set wins.
        batch = batch_settings(dim) if self.preset == "auto" else {}
        if constrained and batch:
            batch["q"] = 1
        q = self.q if "q" in self.model_fields_set else batch.pop("q", self.q)
        batch.pop("q", None)
        try:
            base = TuningConfig(n_mesh=self.n_mesh, q=q, seed=self.seed, **{**batch, **extra})
        except TypeError as exc:
            raise UserInputError("tuning_options", str(exc), "set n_mesh, q and seed as design options.") from None
        if self.budget is None:
            return base
        fixed = base.n_design(dim)
        if self.budget < fixed + 1 and not budget_floor:
            return base
        if self.budget < fixed + 1:
            seeds = fixed - int(base.include_initial) - base.n_mesh
            raise UserInputError(
                option_name("budget"), f"must be an integer of at least {fixed + 1} ({int(base.include_initial)} initial + "
                f"{seeds} seed points + {base.n_mesh} mesh + 1 BO), got {self.budget!r}.",
                f"raise --budget to {fixed + 1} or more, or lower --n-mesh.")
        return replace(base, n_bo_evaluations=self.budget - fixed)

    def cache_path(self, out_dir: Path) -> Path | None:
        """The artifact cache folder, or ``None`` when caching is off."""
        if self.cache_dir is False:
            return None
        return Path(self.cache_dir) if self.cache_dir else out_dir / "cache"


#: The most control steps one evaluation may simulate (all segments of the scenario, at least as
#: long as the plan's first settling window or 2.5 x the largest settling goal): about 30 x the paper's
#: gas-preheater scenario (17 568 steps). The engine's memory grows with it (~2 kB a step, times the
#: batch), so a figure past it is a unit slip (ms for s) or a window far off the plant's time scales.
MAX_STEPS_PER_EVALUATION = 500_000
#: The most control steps of one settling probe's longest window (one trajectory, not a batch):
#: 12 x the longest of the example plants (wood_berry: 4200 min at 0.025 min, 168 000 steps).
MAX_STEPS_PER_PROBE_WINDOW = 2_000_000


def _unit_slip(value: float, unit: str) -> str:
    """The question a too-large time figure raises: a ms/s slip in seconds, another unit otherwise."""
    return f"is {value:g} meant as {value / 1000:g}?" if unit == "s" else f"is {value:g} a figure in another unit?"


def check_work_size(plant, plan, goals, dt_control_s: float) -> None:
    """Refuse, before any work, a design whose numbers imply more simulated steps than the engine can hold.

    First the plausibility of the largest settling goal: longer than the plan's longest settling
    window (derived from the plant, or ``--max-horizon``) it does not constrain the loops and is most
    often a unit slip. Then the size: it reads the plan (the control interval ``dt_control_s`` as the stages will use it, the settling
    windows) and the goals (segments of ``SEGMENT_PER_SETTLING_TIME`` x the largest settling goal,
    a probe window of ``SETTLING_PROBE_PER_SETTLING_TIME`` x it, a control interval fine enough for
    the tightest one) and counts the control steps they imply: the longest settling-probe window,
    and one evaluation of the step-test scenario (four segments per set-point and disturbance
    channel, each at least the plan's first settling window).

    Raises:
        UserInputError: naming the number that sizes the work (a settling goal, ``--dt``,
            ``--max-horizon``), the steps it implies, the bound, and what to set.
    """
    from ..goals import design_stage as goal_stage
    from ..simulation.scenario import step_test_scenario

    unit, ts = plant.time_unit, plan.time_scales
    cvs = [c.name for c in plant.cvs]
    largest = None if goals is None else goals.largest_settling_time_max(cvs)
    tightest = None if goals is None else goals.smallest_settling_time_max(cvs)
    slow = float(getattr(ts, "slow_time", None) or 0.0)
    scale = f" (the plant's slowest relevant time constant is {slow:g} {unit})" if slow > 0 else ""

    def goal_field(value: float) -> str:  # the goal as the user wrote it: its CV's entry, or all_cvs
        for c in cvs:
            g = goals.for_cv(c)
            if g is not None and g.settling_time_max == value:
                own = goals.cvs.get(c)
                return f"goals.cvs.{c}.settling_time_max" if own is not None and own.settling_time_max == value \
                    else "goals.all_cvs.settling_time_max"
        return "goals"

    window = float(ts.settling_max_horizon)
    # Plausibility before size: a settling goal longer than the longest settling window the plan
    # derived from the plant asks for less than the plant does by itself, which is most often a unit
    # slip (ms for s, s for min); the goal-segment cap would otherwise make it a bounded but pointless run.
    if largest is not None and largest > window:
        raise UserInputError(goal_field(largest), f"= {largest:g} {unit} is longer than the longest settling "
                             f"window this design plans for the plant ({window:g} {unit}){scale}: a goal that "
                             "loose does not constrain the loops.",
                             f"settling times are in the model's time unit ({unit}): {_unit_slip(largest, unit)} "
                             f"To keep the goal, set --max-horizon (or "
                             f"MODEL_METADATA.control.max_horizon) to at least {largest:g}.")
    if largest is not None:
        window = max(window, goal_stage.SETTLING_PROBE_PER_SETTLING_TIME * largest)
    segment = max(float(ts.settling_initial_horizon),
                  goal_stage.SEGMENT_PER_SETTLING_TIME * largest if largest is not None else 0.0)
    n_segments = len(step_test_scenario(plant, segment, dt_control_s=dt_control_s).segments)
    scenario_steps, window_steps = n_segments * segment / dt_control_s, window / dt_control_s
    if scenario_steps <= MAX_STEPS_PER_EVALUATION and window_steps <= MAX_STEPS_PER_PROBE_WINDOW:
        return
    if scenario_steps > MAX_STEPS_PER_EVALUATION:
        figure = (f"{n_segments} scenario segments of at least {segment:g} {unit} at a control interval of "
                  f"{dt_control_s:g} {unit} imply {scenario_steps:,.0f} simulated steps per evaluation, above the "
                  f"{MAX_STEPS_PER_EVALUATION:,} autoctl allows")
    else:
        figure = (f"a settling-probe window of {window:g} {unit} at a control interval of {dt_control_s:g} {unit} "
                  f"implies {window_steps:,.0f} simulated steps, above the {MAX_STEPS_PER_PROBE_WINDOW:,} autoctl "
                  "allows")
    if tightest is not None and dt_control_s < float(ts.dt_control):
        raise UserInputError(goal_field(tightest), f"= {tightest:g} {unit} asks for a control interval of "
                             f"{dt_control_s:g} {unit} to resolve it: {figure}{scale}.",
                             f"settling times are in the model's time unit ({unit}): check the figure, or set "
                             f"--dt to a coarser control interval (the plant's is {float(ts.dt_control):g} {unit}).")
    if largest is not None and max(segment, window) > max(float(ts.settling_initial_horizon),
                                                           float(ts.settling_max_horizon)):
        raise UserInputError(goal_field(largest), f"= {largest:g} {unit}: {figure}{scale}.",
                             f"settling times are in the model's time unit ({unit}): {_unit_slip(largest, unit)} "
                             "Or set --dt to a coarser control interval.")
    raise UserInputError("dt_control_s (--dt)", f"{figure}{scale}.",
                         "set a coarser --dt (or MODEL_METADATA.control.dt), or a shorter --max-horizon.")
