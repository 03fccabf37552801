"""What a design does differently when it has goals: control interval, scenario, constrained tuning, verdicts.

Kept apart from the orchestrator so that ``design()`` only calls these few functions:

* :func:`control_interval`: a control interval fine enough to resolve the tightest settling goal;
* :func:`goal_scenario`: the generated step-test scenario, with segments long enough to measure the
  settling goals on (and to see whether the response stays settled);
* :func:`settling_probe_horizon`: the initial controller's settling probe window, long enough for
  the slow loop a slow settling window asks for;
* ``GOAL_KP_FACTORS`` / ``GOAL_KI_FACTORS``: the wider default tuning box of a design with goals;
* :func:`tune_to_goals`: the constrained tuner on :class:`~autoctl.goals.evaluation.GoalEvaluator`;
* :func:`goals_evidence`: the ``goals`` section of evidence.json (definition, verdicts, infeasibility);
* :func:`controller_structure`: PI or PID per loop (:mod:`autoctl.controller.structure`), with the reason.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from .evaluation import GoalEvaluator
from .frequency_domain import default_analyzer
from .spec import DesignGoals
from .verdicts import all_met, total_violation, unmeasured, unmet

#: Control intervals per tightest settling_time_max (so the settling time is resolved to ~2 %).
INTERVALS_PER_SETTLING_TIME = 50
#: A plant with a lightly damped pole pair gets this many times more intervals per settling time:
#: the PID that damps it needs a filter and a closed-loop time constant well inside the interval.
LIGHTLY_DAMPED_INTERVAL_FACTOR = 4
#: A PID loop's control interval, at most this fraction of the fastest unstable time constant.
PID_INTERVAL_PER_UNSTABLE_TIME = 0.02
#: Segment length as a multiple of the largest settling_time_max (settle, then stay settled).
SEGMENT_PER_SETTLING_TIME = 2.5
#: The initial controller's settling probe (the scenario strategy's) runs up to this multiple of
#: the largest settling_time_max: a goal may ask for a slower loop than the plant's time scales.
SETTLING_PROBE_PER_SETTLING_TIME = 5.0
#: Bounded work: a goal segment (SEGMENT_PER_SETTLING_TIME x the largest settling goal) holds at
#: most this many control intervals. A plant whose fastest relevant mode is far faster than the
#: settling goal asks (a high-order Padé delay: poles at ~10 / theta) would otherwise get a control
#: interval of a hundredth of the dead time and 100,000s of steps per evaluation; the interval is
#: coarsened up to this bound, never beyond the settling goal's own resolution.
MAX_INTERVALS_PER_GOAL_SEGMENT = 10_000
#: The tuning box of a design with goals, as factors of the initial gains (log scale): a goal can
#: ask for a loop two decades away from where J alone would look, so the box spans them.
GOAL_KP_FACTORS = (0.1, 10.0)
GOAL_KI_FACTORS = (0.01, 100.0)


def control_interval(goals: DesignGoals | None, plant, default: float) -> float:
    """``default``, or finer where a settling goal, or a PID loop's unstable pair, needs it; or
    coarser where ``default`` would give a goal segment more than :data:`MAX_INTERVALS_PER_GOAL_SEGMENT`
    intervals (up to the settling goal's resolution, never past a finer limit below).

    The finer interval is a 1-2-5 number (0.2, 0.1, 0.05, ...), so the round horizons the settling
    probes use (50, 100, ... time units) stay whole numbers of intervals. A plant with two or more
    unstable modes (where :mod:`autoctl.controller.structure` picks PID) gets at most
    ``PID_INTERVAL_PER_UNSTABLE_TIME`` of its fastest unstable time constant: the sampled PID loop
    keeps usable margins only well inside it. A plant with a lightly damped pole pair (where the
    structure choice looks for a PID) gets ``LIGHTLY_DAMPED_INTERVAL_FACTOR`` times more intervals.
    """
    if goals is None:
        return default
    names = [c.name for c in plant.cvs]
    tightest, largest = goals.smallest_settling_time_max(names), goals.largest_settling_time_max(names)
    eig = _eigenvalues(plant)
    per_settling = INTERVALS_PER_SETTLING_TIME * (LIGHTLY_DAMPED_INTERVAL_FACTOR if _lightly_damped(eig) else 1)
    wanted = default if tightest is None else tightest / per_settling
    fastest_unstable = _fastest_unstable_pair_rate(eig)
    if fastest_unstable is not None:
        wanted = min(wanted, PID_INTERVAL_PER_UNSTABLE_TIME / fastest_unstable)
    if wanted >= default:
        bounded = None if largest is None else SEGMENT_PER_SETTLING_TIME * largest / MAX_INTERVALS_PER_GOAL_SEGMENT
        if bounded is None or bounded <= default:
            return default
        return min(_nice_ceil(bounded), _nice_floor_125(wanted))
    return _nice_floor_125(wanted)


def _nice_floor_125(value: float) -> float:
    """The largest 1-2-5 number (..., 0.1, 0.2, 0.5, 1, ...) not above ``value``."""
    exponent = math.floor(math.log10(value))
    mantissa = max(m for m in (1.0, 2.0, 5.0) if m * 10.0 ** exponent <= value)
    return float(f"{mantissa * 10.0 ** exponent:.3g}")


def _nice_ceil(value: float) -> float:
    """The smallest 1-2-5 number not below ``value``."""
    exponent = math.floor(math.log10(value))
    mantissa = min(m for m in (1.0, 2.0, 5.0, 10.0) if m * 10.0 ** exponent >= value * (1 - 1e-12))
    return float(f"{mantissa * 10.0 ** exponent:.3g}")


def _eigenvalues(plant):
    """Eigenvalues of the plant's linearization at the nominal point (None when it cannot be linearized)."""
    import numpy as np

    from ..analysis.linear import linearize

    try:
        return np.linalg.eigvals(np.asarray(linearize(plant).A, float))
    except Exception:  # a plant the linearization cannot handle keeps its interval; the design reports it later
        return None


def _lightly_damped(eig) -> bool:
    """Whether the plant has a lightly damped complex pole pair (analysis.loop_targets)."""
    from ..analysis.loop_targets import least_damped_light_pair

    return eig is not None and least_damped_light_pair(eig) is not None


def _fastest_unstable_pair_rate(eig) -> float | None:
    """The fastest unstable rate (1 / time unit) of a plant with at least two unstable modes, else None."""
    import numpy as np

    from ..controller.structure import PID_UNSTABLE_POLES, UNSTABLE_TOLERANCE

    if eig is None or eig.size == 0:
        return None
    scale = max(1.0, float(np.max(np.abs(eig), initial=0.0)))
    unstable = eig[eig.real > UNSTABLE_TOLERANCE * scale]
    return float(np.max(unstable.real)) if unstable.size >= PID_UNSTABLE_POLES else None


def settling_probe_horizon(goals: DesignGoals | None, plant, default: float) -> float:
    """``default``, or ``SETTLING_PROBE_PER_SETTLING_TIME`` x the largest settling goal where that is longer.

    The initial gains follow the settling goal (``ctx.auto_pi``), so a slow window (a maximum far
    above the plant's own time scales) gives a loop slower than the time plan's probe window.
    """
    largest = None if goals is None else goals.largest_settling_time_max([c.name for c in plant.cvs])
    return default if largest is None else max(default, SETTLING_PROBE_PER_SETTLING_TIME * largest)


def goal_scenario(goals: DesignGoals | None, scenario, plant, dt_control_s: float):
    """The scenario with segments of at least ``SEGMENT_PER_SETTLING_TIME`` x the largest settling goal.

    Only a block-built step test (``t_block_s`` set) is lengthened; any other scenario is kept as
    generated. Returns ``(scenario, note)``.
    """
    if goals is None or scenario.t_block_s is None:
        return scenario, ""
    largest = goals.largest_settling_time_max([c.name for c in plant.cvs])
    if largest is None:
        return scenario, ""
    wanted = SEGMENT_PER_SETTLING_TIME * largest
    if scenario.t_block_s >= wanted:
        return scenario, ""
    from ..simulation.scenario import step_test_scenario

    first = next((s for s in scenario.segments if s.offset_n), None)
    step_n = abs(first.offset_n) if first is not None else 0.1
    include_d = any(ev.signal == "disturbance" for ev in scenario.events)
    longer = step_test_scenario(plant, wanted, step_n=step_n, include_disturbances=include_d,
                                dt_control_s=dt_control_s, settling_times_s=dict(scenario.settling_times_s),
                                name=scenario.name)
    longer = longer.model_copy(update={"rationale": (scenario.rationale + "; " if scenario.rationale else "")
                                       + f"segments lengthened to {SEGMENT_PER_SETTLING_TIME} x the largest "
                                       f"settling_time_max ({largest:g} {plant.time_unit})"})
    note = (f"segments lengthened from {scenario.t_block_s:g} to {longer.t_block_s:g} {plant.time_unit} "
            "to measure the settling goals")
    return longer, note


def controller_structure(goals: DesignGoals, spec, plant, dt_control_s: float, linear=None):
    """``(spec, record)``: the spec with PID where a loop needs it, and one record per loop.

    PI stays the default (the same spec object comes back). A loop becomes PID when

    1. its channel has two or more unstable poles (:mod:`autoctl.controller.structure`); or
    2. its CV has goals that no PI candidate meets on the sampled linearized channel while a PID
       candidate does, or its channel has a lightly damped pole pair and a PID candidate meets the
       goals (:mod:`autoctl.analysis.loop_targets`); the PID candidate's gains become the loop's
       initial gains.

    The record (``cv``, ``mv``, ``structure``, ``reason``, ``unstable_poles``) goes into the generate
    stage's evidence. The PID placement speed honours the loop's ``settling_time_max`` goal.
    """
    from ..analysis.linear import linearize
    from ..analysis.robustness import pid_loop_score
    from ..controller.structure import LoopStructure, as_pid_loop, rebuilt, with_structures

    linear = linear if linear is not None else linearize(plant)
    cv_names, mv_names = [c.name for c in plant.cvs], [m.name for m in plant.mvs]
    # With a static decoupler each loop acts on its channel of the decoupled plant P D.
    linear = linear.with_input_mixing(spec.input_mixing(mv_names))
    settling = {cv: goals.smallest_settling_time_max([cv]) for cv in cv_names}

    def score(choice, *gains):
        return pid_loop_score(linear, cv_names.index(choice.cv), mv_names.index(choice.mv), dt_control_s)(*gains)

    converted, choices = with_structures(spec, linear, cv_names, mv_names, dt_control_s,
                                         settling_time_max={k: v for k, v in settling.items() if v is not None},
                                         score=score)
    loops, params, changed = list(converted.loops), list(converted.parameters), False
    for index, choice in enumerate(choices):
        if choice.structure != "pi" or converted.loops[index].structure != "pi":  # a lead-lag loop stays one
            continue
        i, j = cv_names.index(choice.cv), mv_names.index(choice.mv)
        pid, reason = _goal_driven_structure(linear, i, j, dt_control_s, loop_targets(goals, choice.cv),
                                             plant.time_unit)
        if pid is not None:
            loops, params = as_pid_loop(loops, params, index, pid.sign, pid.kp, pid.ki, pid.kd,
                                        pid.derivative_filter_s, setpoint_weight_b=pid.setpoint_weight_b,
                                        setpoint_weight_c=pid.setpoint_weight_c)
            changed = True
        choices[index] = LoopStructure(choice.cv, choice.mv, "pid" if pid is not None else "pi",
                                       reason if pid is not None else choice.reason + (f"; {reason}" if reason else ""),
                                       choice.unstable_poles)
    if changed:
        converted = rebuilt(spec, loops, params, choices)
    return converted, [c.as_dict() for c in choices]


def loop_targets(goals: DesignGoals, cv: str):
    """The :class:`~autoctl.analysis.loop_targets.LoopTargets` of CV ``cv``'s loop from ``goals``."""
    from ..analysis.loop_targets import LoopTargets

    g = goals.for_cv(cv)
    if g is None:
        return LoopTargets(sensitivity_peak_max=goals.sensitivity_peak_max)
    return LoopTargets(settling_time_max=g.settling_time_max, settling_time_min=g.settling_time_min,
                       settling_band_percent=g.settling_band_percent, rise_time_max=g.rise_time_max,
                       overshoot_max_percent=g.overshoot_max_percent, phase_margin_min_deg=g.phase_margin_min_deg,
                       gain_margin_min_db=g.gain_margin_min_db, sensitivity_peak_max=goals.sensitivity_peak_max)


def _goal_driven_structure(linear, i: int, j: int, dt: float, targets, time_unit: str):
    """``(the PID candidate to use or None, the reason)`` for a loop the pole rule left PI."""
    from ..analysis import loop_targets as lt
    from ..analysis.linear import channel_realization

    # The loop alone on what it acts on: modes its MV cannot move or its CV cannot see are left out.
    linear, i, j = channel_realization(linear, i, j), 0, 0
    damped = lt.lightly_damped_pair(linear, i, j)
    if targets.is_empty and damped is None:
        return None, ""
    pi, pi_tried = (None, []) if damped is not None else lt.first_meeting(
        linear, i, j, dt, lt.pi_candidates(linear, i, j, dt, targets), targets)
    if pi is not None:
        return None, f"a PI from the rules meets the loop's goals on the linearization ({pi.describe(time_unit)})"
    pid, pid_tried = lt.first_meeting(linear, i, j, dt, lt.pid_candidates(linear, i, j, dt, targets), targets)
    refined = 0
    if pid is None and not targets.is_empty:  # no rule's PID meets: search from the nearest one
        pid, refined = lt.refined_meeting(linear, i, j, dt, pid_tried, targets)
    tried = f"{len(pid_tried)} tried" + (f", then {refined} in a local search from the nearest" if refined else "")
    if damped is not None:
        why = f"the channel has a lightly damped pole pair (damping {damped[0]:.3g}, {damped[1]:.4g} rad/{time_unit})"
        if pid is None:
            return None, why + f", but no PID candidate ({tried}) meets the goals on the linearization"
        return pid, f"{why}: PID, initial gains {pid.describe(time_unit)}"
    closest = min(pi_tried, key=lambda c: len(c.missed), default=None)
    missed = "" if closest is None else f" (closest: {closest.describe(time_unit)}, misses {', '.join(closest.missed)})"
    if pid is None:
        return None, (f"neither a PI ({len(pi_tried)} tried) nor a PID ({tried}) meets the goals on "
                      f"the linearization{missed}: PI kept, the tuner reports what it cannot meet")
    return pid, (f"no PI of {len(pi_tried)} tried meets the loop's goals on the linearization{missed}; a PID does"
                 + (f" (after {refined} steps of a local search from the nearest of {len(pid_tried)})" if refined else "")
                 + f": {pid.describe(time_unit)}")


def tune_to_goals(evaluator: GoalEvaluator, box, config, *, history=(), on_evaluation=None, trust_region=None,
                  global_bounds=None, **resume):
    """Constrained BO of J subject to every measured goal (see :mod:`autoctl.tuning.constrained`).

    ``resume``: the recorded BO rounds (``steps``, ``on_step``, ``verify``) as for :func:`autoctl.tuning.tune`.
    """
    from ..tuning.constrained import tune_constrained

    return tune_constrained(evaluator.constrained_objective, box, config, labels=evaluator.constraint_labels,
                            history=history, on_evaluation=on_evaluation, trust_region=trust_region,
                            global_bounds=global_bounds, **resume)


class _Summaries(Mapping):
    """θ bytes -> the engine's Evaluation of that θ, read from the evaluator's cache."""

    def __init__(self, evaluator: GoalEvaluator) -> None:
        self._cache = evaluator.cache

    def __getitem__(self, key):
        return self._cache[key][2]

    def __iter__(self):
        return iter(self._cache)

    def __len__(self) -> int:
        return len(self._cache)


@dataclass
class GoalRun:
    """The tuning stage of a design with goals: evaluator, constrained result, scenario note."""

    goals: DesignGoals
    evaluator: GoalEvaluator
    note: str = ""
    constrained: object = None

    @classmethod
    def start(cls, goals: DesignGoals, engine, make_analyzer=None, note: str = "") -> "GoalRun":
        """Goals on ``engine``; frequency goals use ``make_analyzer`` (default: analysis.robustness)."""
        analyzer = None
        if goals.needs_frequency_analysis:
            make = make_analyzer or default_analyzer
            analyzer = make(engine.plant, engine.controller, engine.settings.dt_control_s)
        return cls(goals, GoalEvaluator(goals, engine, analyzer), note)

    @property
    def evaluations(self) -> Mapping:
        return _Summaries(self.evaluator)

    def tune(self, box, config, *, history=(), on_evaluation=None, trust_region=None, global_bounds=None, **resume):
        self.constrained = tune_to_goals(self.evaluator, box, config, history=history, on_evaluation=on_evaluation,
                                         trust_region=trust_region, global_bounds=global_bounds, **resume)
        return self.constrained.tuning

    def stage_summary(self) -> dict:
        return {"goals_feasible": bool(self.constrained.feasible), "feasible_evaluations": self.constrained.n_feasible}

    def verdicts(self, theta, sim):
        return self.evaluator.verdicts(theta, sim)

    def evidence(self, replayed, baseline_theta) -> dict:
        """The evidence's ``goals`` section for the replays of baseline and best."""
        return goals_evidence(self.goals, self.evaluator, baseline_theta, replayed.baseline,
                              self.constrained.best_theta, replayed.best, self.constrained, self.note)


def goals_evidence(goals: DesignGoals, evaluator: GoalEvaluator, baseline_theta, baseline_sim, best_theta, best_sim,
                   constrained, note: str = "") -> dict:
    """The evidence record's ``goals`` section."""
    base = evaluator.verdicts(baseline_theta, baseline_sim)
    best = evaluator.verdicts(best_theta, best_sim)
    return {
        "definition": goals.model_dump(mode="json", exclude_defaults=True),
        "constraints": list(evaluator.constraint_labels),
        "baseline": [v.model_dump(mode="json") for v in base],
        "optimized": [v.model_dump(mode="json") for v in best],
        "all_met": all_met(best),
        "baseline_all_met": all_met(base),
        "feasible_evaluations": constrained.n_feasible,
        "feasible_found": bool(constrained.feasible),
        "infeasible": {k: float(v) for k, v in constrained.violations.items()},
        "total_violation": total_violation(best),
        "unmet": [v.describe() for v in unmet(best)],
        "unmeasured": [v.describe() for v in unmeasured(best)],
        "note": note,
        "selection": ("lowest J among the evaluations that meet every measured goal" if constrained.feasible else
                      "no evaluation met every goal: the least-violating one (smallest sum of normalized "
                      "violations)"),
    }
