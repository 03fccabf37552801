"""Validation beyond the tuning scenario: larger set-point and disturbance steps, both ways, judged per step.

The tuner sees only the evaluation scenario's small steps (±0.1 normalized by default). A gain that
is good there can limit-cycle on a larger step where the plant's gain is higher (a titration
curve), or lose stability once an MV saturates. After tuning, and during tuning in the ``auto``
preset, each controller is therefore also simulated on a *validation scenario*: every paired CV's
set-point stepped ``VALIDATION_STEP_FACTOR`` times the tuning scenario's largest step of that CV, up
and then down (each held one segment, back to nominal in between), where the plant can hold it at
steady state (:func:`autoctl.analysis.reachability.reachable_offsets`) and inside the CV's range;
then every measured disturbance the tuning scenario steps, the same way, inside its range and cut to
what the paired MVs can reject at steady state (:func:`~autoctl.analysis.reachability.rejectable_loads`). With as
many segments per channel as the tuning scenario's step test, the segments are as long as its.
Last, each operating point ``MODEL_METADATA.control.operating_points`` lists (set-points and
disturbances moved together from the nominal point) that the paired MVs can hold at steady state
(:func:`~autoctl.analysis.reachability.holdable_point`): the move there, held one segment and
judged like a load change (every CV to its set-point, on the scale of the point's largest set-point
move), then back.

The validation scenario has the tuning scenario's length, so it runs on the tuning engine's
compiled functions (:meth:`ClosedLoopEngine.with_scenario`): no second compilation. With
operating points it is as long as its segments need (the tuning scenario's length each), and
compiled apart where that is longer.

Each step gets one verdict (:class:`StepVerdict`); the band is the run's settling band times the
set-point step (after a disturbance step: times the largest validation set-point step, so a load
change is judged on the scale the set-points are):

* ``unstable``: the run failed (non-finite values, a state left its domain);
* ``oscillates``: not settled at the segment's end and the error crossed the settling band from one
  side to the other at least ``OSCILLATION_CROSSINGS`` times in the segment's second half (any loop:
  the stepped CV or another one, which a large step can set cycling through the interaction);
* ``not settled``: the stepped CV (after a disturbance step: any CV) is outside the run's settling
  band at the segment's end (slow, saturated, or levelling off with an offset), without oscillating;
* ``passed``.

The tuner's criterion (``auto`` preset, no goals): a candidate that would become the incumbent and
is unstable on, or oscillates on, a step on which the *initial* controller does neither (it passes,
or is merely slow) is penalized like a fragile or failed run (:meth:`Validator.screen`; only
would-be incumbents are simulated, since only they can end as the result). Steps the initial
controller oscillates on or loses are reported and not held against the candidates; ``not
settled`` is reported, never penalized (a slow response is already costly in J).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Sequence

import numpy as np

from ..analysis.reachability import holdable_point, reachable_offsets, rejectable_loads
from ..analysis.settling import setpoint_settling_time
from ..simulation.scenario import Scenario, ScenarioEvent, ScenarioSegment, step_test_scenario

VALIDATION_STEP_FACTOR = 3.0
"""Validation steps are this many times the tuning scenario's largest step of each CV and disturbance."""

OSCILLATION_CROSSINGS = 4
"""Band-to-band crossings in a segment's second half that make an unsettled response oscillating
(two full periods: a decaying oscillation that is still this lively at the end is not acceptable)."""

RANGE_MARGIN = 0.05
"""A validation set-point (or disturbance) stays this fraction of its normalized range inside its limits."""

PENALIZED = ("unstable", "oscillates")

#: The segment channel of a move to an operating point: this prefix and the point's name.
OPERATING_POINT = "operating_point:"


@dataclass(frozen=True)
class ValidationStep:
    """One step of the validation scenario: ``channel`` (a CV's set-point, or a disturbance) stepped by
    ``step_n`` (normalized); or, with ``signal`` ``"operating_point"``, the move to the operating point
    named ``channel``, ``step_n`` the scale it is judged on (its largest set-point move)."""

    channel: str
    signal: str  # "setpoint" | "disturbance" | "operating_point"
    step_n: float
    start: int  # first sample of the step's segment
    stop: int   # one past its last sample

    @property
    def label(self) -> str:
        if self.signal == "operating_point":
            return f"operating point {self.channel}"
        return f"{self.channel} {self.step_n:+.3g} " + ("set-point" if self.signal == "setpoint" else "disturbance")


@dataclass(frozen=True)
class StepVerdict:
    verdict: str            # passed | not settled | oscillates | unstable
    detail: str
    settling_time: float | None  # model time unit, from the step; None when not settled

    def as_dict(self) -> dict[str, Any]:
        return {"verdict": self.verdict, "detail": self.detail, "settling_time": self.settling_time}


def largest_tuning_steps(scenario: Scenario, nominal_n: dict[str, float], signal: str = "setpoint") -> dict[str, float]:
    """Per channel of ``signal`` (``nominal_n``: its normalized nominal), the largest step of the tuning
    scenario, normalized (absent: never stepped)."""
    levels = dict(nominal_n)
    largest: dict[str, float] = {}
    for e in sorted((e for e in scenario.events if e.signal == signal), key=lambda ev: ev.time_s):
        if e.channel not in levels:
            continue
        jump = abs(e.value_n - levels[e.channel])
        levels[e.channel] = e.value_n
        if jump > 0:
            largest[e.channel] = max(largest.get(e.channel, 0.0), jump)
    return largest


def _inside_range(c, offsets: Sequence[float], notices: list[str]) -> list[float]:
    """``offsets`` (normalized, from the nominal) cut to stay ``RANGE_MARGIN`` inside channel ``c``'s range."""
    lo, hi = c.bounds_n if c.bounds_n is not None else (0.0, 1.0)
    room = RANGE_MARGIN * (hi - lo)
    kept = []
    for offset in offsets:
        limit = (hi - room - c.nominal_n) if offset > 0 else (lo + room - c.nominal_n)
        clipped = offset if abs(offset) <= abs(limit) else limit
        if abs(clipped) < abs(offset):
            notices.append(f"{c.name}: the {offset:+.3g} validation step is cut to {clipped:+.3g} to stay inside "
                           f"its range")
        kept.append(float(clipped))
    return kept


def validation_scenario(plant, tuning: Scenario, pairs: Sequence[dict], dt_control_s: float, *,
                        factor: float = VALIDATION_STEP_FACTOR,
                        load_pairs: Sequence[dict] | None = None) -> tuple[Scenario | None, list[str]]:
    """The validation scenario (the tuning scenario's length where it fits, on the control grid) and its notices.

    ``load_pairs``: which MV takes each CV's load at steady state, where that is not its loop's
    (default ``pairs``). ``None`` when no looped CV has a set-point step to enlarge (the tuning
    scenario steps none).
    """
    cvs = {c.name: c for c in plant.cvs}
    base = largest_tuning_steps(tuning, {name: c.nominal_n for name, c in cvs.items()})
    notices: list[str] = []
    chosen = [dict(p) for p in pairs if p["cv"] in base]
    if not chosen:
        return None, ["the tuning scenario steps no looped set-point; nothing to validate beyond it"]
    reach = reachable_offsets(plant, chosen, 0.0, steps={p["cv"]: factor * base[p["cv"]] for p in chosen})
    offsets: dict[str, tuple[float, float]] = {}
    for p in chosen:
        cv, entry = p["cv"], reach[p["cv"]]
        if entry["offsets"] is None:
            notices.append(f"{cv}: no {factor:g}x step either way can be held at steady state; not validated")
            continue
        if entry["notice"]:
            notices.append(entry["notice"])
        kept = _inside_range(cvs[cv], entry["offsets"], notices)
        if all(abs(k) <= base[cv] for k in kept):
            notices.append(f"{cv}: no step larger than the tuning scenario's fits the CV's range; not validated")
            continue
        offsets[cv] = (kept[0], kept[1])
    offsets |= _load_steps(plant, tuning, load_pairs or pairs, factor, notices)
    points = _operating_points(plant, load_pairs or pairs, [o for cv in cvs if cv in offsets for o in offsets[cv]],
                               notices)
    if not any(cv in offsets for cv in cvs) and not points:
        return None, notices
    stepped = [c for c in plant.cvs if c.name in offsets]
    stepped_d = [d for d in plant.disturbances if d.name in offsets]
    n_segments = 4 * (len(stepped) + len(stepped_d)) + 2 * len(points)
    steps_total = int(round(tuning.duration_s / dt_control_s))
    natural = (tuning.t_block_s or tuning.duration_s / max(1, len(tuning.segments))) / dt_control_s
    block_steps = min(max(1, math.floor(steps_total / n_segments)), max(1, math.ceil(natural - 1e-9)))
    if points:  # segments as long as the tuning scenario's; the scenario longer if need be (compiled apart)
        block_steps = max(1, math.ceil(natural - 1e-9))
    duration_s = max(tuning.duration_s, n_segments * block_steps * dt_control_s)
    # The paper's step test over the validated channels only (a view of the plant with just those).
    block_s = block_steps * dt_control_s
    sc = step_test_scenario(SimpleNamespace(cvs=stepped, disturbances=stepped_d), block_s, dt_control_s=dt_control_s,
                            offsets_n=offsets, name="validation") if stepped or stepped_d else \
        Scenario(name="validation", duration_s=duration_s, t_block_s=block_s)
    events, segments = _with_operating_points(sc, points, 4 * (len(stepped) + len(stepped_d)) * block_s, block_s)
    # The tuning scenario's length where it fits, so the tuning engine's compiled functions run it: the
    # last (back-to-nominal) segment is held to the end.
    segments[-1] = ScenarioSegment(**{**segments[-1].model_dump(), "end_s": duration_s})
    return sc.model_copy(update={"duration_s": duration_s, "events": events, "segments": segments}), notices


def _load_steps(plant, tuning: Scenario, pairs: Sequence[dict], factor: float, notices: list[str]) -> dict:
    """The validation's disturbance steps ``{name: (first, second)}``: ``factor`` x the tuning scenario's
    largest, inside each one's range, then cut to what the paired MVs can reject at steady state (a load
    no controller can take would judge the plant, not the controller)."""
    dists = {d.name: d for d in plant.disturbances}
    base_d = largest_tuning_steps(tuning, {name: d.nominal_n for name, d in dists.items()}, "disturbance")
    loads = {}
    for name, size in base_d.items():
        kept = _inside_range(dists[name], (factor * size, -factor * size), notices)
        if all(abs(k) <= size for k in kept):
            notices.append(f"{name}: no step larger than the tuning scenario's fits the disturbance's range; "
                           "not validated")
            continue
        loads[name] = (kept[0], kept[1])
    out = {}
    for name, entry in (rejectable_loads(plant, [dict(p) for p in pairs], loads) if loads else {}).items():
        if entry["notice"]:
            notices.append(entry["notice"] + ("; not validated" if entry["offsets"] is None else ""))
        if entry["offsets"] is not None:
            out[name] = (entry["offsets"][0], entry["offsets"][1])
    return out


def _with_operating_points(scenario: Scenario, points: list[dict], start_s: float, block_s: float):
    """``scenario``'s events and segments, then for each operating point from ``start_s`` on: the move
    there, held a segment (judged), and back, held a segment (not judged)."""
    events, segments = list(scenario.events), list(scenario.segments)
    for k, point in enumerate(points):
        go = start_s + 2 * k * block_s
        back = go + block_s
        for signal, name, value in point["moves"]:
            events += [ScenarioEvent(time_s=go, signal=signal, channel=name, value_n=value),
                       ScenarioEvent(time_s=back, signal=signal, channel=name, value_n=point["nominal"][name])]
        segments += [ScenarioSegment(label=f"operating point {point['name']}", start_s=go, end_s=back,
                                     channel=OPERATING_POINT + point["name"], offset_n=point["scale"]),
                     ScenarioSegment(label=f"back from {point['name']}", start_s=back, end_s=back + block_s,
                                     channel=OPERATING_POINT + point["name"], offset_n=0.0)]
    return events, segments


def steps_of(scenario: Scenario, dt_control_s: float) -> list[ValidationStep]:
    """The steps of a validation scenario (the back-to-nominal segments are not judged)."""
    signals = {e.channel: e.signal for e in scenario.events}
    out = []
    n = int(round(scenario.duration_s / dt_control_s))
    for seg in scenario.segments:
        if seg.offset_n == 0 or seg.channel is None:
            continue
        start = int(math.ceil(seg.start_s / dt_control_s - 1e-9))
        stop = min(n, int(math.ceil(seg.end_s / dt_control_s - 1e-9)))
        if seg.channel.startswith(OPERATING_POINT):
            channel, signal = seg.channel[len(OPERATING_POINT):], "operating_point"
        else:
            channel, signal = seg.channel, signals[seg.channel]
        out.append(ValidationStep(channel, signal, float(seg.offset_n), start, stop))
    return out


def _operating_points(plant, pairs: Sequence[dict], setpoint_steps: Sequence[float], notices: list[str]) -> list[dict]:
    """``MODEL_METADATA.control.operating_points`` the paired MVs can hold at steady state, normalized:
    ``{"name", "moves": [(signal, channel, value_n)], "nominal": {channel: value_n}, "scale"}``; the
    scale is the point's largest set-point move, else the largest validation set-point step
    (``setpoint_steps``), else its largest disturbance move. The others are named in ``notices``."""
    cvs = {c.name: c for c in plant.cvs}
    dists = {d.name: d for d in plant.disturbances}
    looped = {p["cv"] for p in pairs}
    out = []
    for point in (getattr(plant, "control", None) or {}).get("operating_points") or ():
        name = point["name"]
        r = {cv: float(cvs[cv].normalization.normalize(v)) for cv, v in point["setpoints"].items() if cv in looped}
        d = {k: float(dists[k].normalization.normalize(v)) for k, v in point["disturbances"].items()}
        ignored = sorted(set(point["setpoints"]) - looped)
        if ignored:
            notices.append(f"operating point {name}: {', '.join(ignored)} has no loop; its set-point is not moved")
        ok, why = holdable_point(plant, pairs, r, d)
        if not ok:
            notices.append(f"operating point {name}: the paired MVs cannot hold it at steady state within their "
                           f"bounds ({why}); not validated")
            continue
        moves = [("setpoint", cv, v) for cv, v in r.items()] + [("disturbance", k, v) for k, v in d.items()]
        nominal = {cv: cvs[cv].nominal_n for cv in r} | {k: dists[k].nominal_n for k in d}
        jumps = [abs(v - cvs[cv].nominal_n) for cv, v in r.items()]
        scale = max(jumps, default=0.0) or max(map(abs, setpoint_steps), default=0.0) or max(
            (abs(v - dists[k].nominal_n) for k, v in d.items()), default=0.0)
        if scale <= 0:
            notices.append(f"operating point {name}: it is the nominal point; not validated")
            continue
        out.append({"name": name, "moves": moves, "nominal": nominal, "scale": float(scale)})
    return out


def _band_crossings(err: np.ndarray, band: float) -> int:
    """How often ``err`` goes from beyond +band to beyond -band or back (with hysteresis: noise inside
    the band does not count)."""
    side = np.where(err > band, 1, np.where(err < -band, -1, 0))
    side = side[side != 0]
    return int(np.count_nonzero(side[1:] != side[:-1]))


def judge(sim, step: ValidationStep, band_fraction: float, reference_n: float | None = None) -> StepVerdict:
    """One controller's verdict on one validation step, from its simulation of the validation scenario.

    The band is ``band_fraction`` of the set-point step; after a disturbance step, of ``reference_n``
    (the largest validation set-point step), since a load step has no CV step of its own.
    """
    k0, k1 = step.start, step.stop
    t = sim.t[k0:k1] - sim.t[k0]
    y, r = sim.y_n[k0:k1], sim.r_n[k0:k1]
    if sim.failed and (sim.failure_time_s is None or sim.failure_time_s < sim.t[k1 - 1] + sim.dt_control_s):
        return StepVerdict("unstable", f"the run fails: {sim.failure_reason}", None)
    if not np.all(np.isfinite(y)):
        return StepVerdict("unstable", "non-finite CV values", None)
    scale = abs(step.step_n) if step.signal != "disturbance" else abs(reference_n or step.step_n)
    band = band_fraction * scale
    half = slice(len(t) // 2, None)
    for i, name in enumerate(sim.cv_names):
        err = y[half, i] - r[half, i]
        crossings = _band_crossings(err, band)
        if crossings >= OSCILLATION_CROSSINGS and np.max(np.abs(err[-max(2, len(err) // 4):])) > band:
            amplitude = float(np.ptp(err[-max(2, len(err) // 4):])) / 2 / scale * 100
            return StepVerdict("oscillates", (
                f"{name} crosses the ±{100 * band_fraction:g} % band {crossings} times in the second half of the "
                f"segment, amplitude {amplitude:.3g} % of the step at its end"), None)
    if step.signal == "setpoint":
        judged = [list(sim.cv_names).index(step.channel)]
    else:  # a load change, or a move to an operating point: every CV to its set-point
        judged = list(range(len(sim.cv_names)))
    settled_at = []
    for j in judged:
        step_j = step.step_n if step.signal == "setpoint" else scale
        event = setpoint_settling_time(t, y[:, j], float(r[-1, j]), step_j, band_fraction=band_fraction)
        if event.settled_s is None:
            offset = abs(float(y[-1, j] - r[-1, j])) / scale * 100
            return StepVerdict("not settled", f"{sim.cv_names[j]} is {offset:.3g} % of the step off its set-point "
                                              "at the segment's end", None)
        settled_at.append(event.settled_s)
    return StepVerdict("passed", "", float(max(settled_at)))


class Validator:
    """The validation scenario on the tuning engine's compiled loop, and the initial controller's verdicts.

    ``screen(thetas, objectives)`` is the tuner's check (a reason for each would-be incumbent that is
    unstable or oscillates on a step the initial controller holds, else None); ``record(...)`` the
    evidence. Build one with :meth:`for_engine`.
    """

    def __init__(self, engine, scenario: Scenario, notices: list[str], theta_initial, *, band_fraction: float) -> None:
        self.engine = engine.with_scenario(scenario)
        self.scenario, self.notices, self.band_fraction = scenario, notices, band_fraction
        self.steps = steps_of(scenario, engine.settings.dt_control_s)
        self.reference_n = max((abs(st.step_n) for st in self.steps if st.signal == "setpoint"), default=None)
        self.initial = self.verdicts_of(self.engine.simulate(theta_initial))
        # The steps the initial controller neither oscillates on nor loses: a candidate may be slower
        # there (J says so), not worse in kind.
        self.criterion = [i for i, v in enumerate(self.initial) if v.verdict not in PENALIZED]
        self._incumbent = math.inf  # the best objective so far of a candidate the screen let through

    @classmethod
    def for_engine(cls, engine, *, band_fraction: float) -> "Validator | None":
        """The validation of a design's tuning ``engine``: its plant, scenario and loops, the initial gains
        (None where the scenario steps no looped set-point)."""
        spec = engine.controller
        pairs = [{"cv": loop.cv, "mv": loop.mv} for loop in spec.loops]
        vp = spec.valve_position
        # With a valve-position loop the slow MV takes a load at steady state, the fast one back at rest.
        load_pairs = None if vp is None else [
            {"cv": p["cv"], "mv": vp.slow_mv if p["mv"] == vp.fast_mv else p["mv"]} for p in pairs]
        scenario, notices = validation_scenario(engine.plant, engine.scenario, pairs, engine.settings.dt_control_s,
                                                load_pairs=load_pairs)
        if scenario is None:
            return None
        return cls(engine, scenario, notices, spec.theta_initial, band_fraction=band_fraction)

    def verdicts_of(self, sim) -> list[StepVerdict]:
        return [judge(sim, step, self.band_fraction, self.reference_n) for step in self.steps]

    def failure_reasons(self, thetas: np.ndarray) -> list[str | None]:
        """Per row of ``thetas``: why the candidate oscillates or is unstable where the initial controller is not
        (None: it holds)."""
        out: list[str | None] = []
        if not self.criterion or len(thetas) == 0:
            return [None] * len(thetas)
        for sim in self.engine.iter_simulations(np.asarray(thetas, float)):
            reason = None
            for i in self.criterion:
                v = judge(sim, self.steps[i], self.band_fraction, self.reference_n)
                if v.verdict in PENALIZED:
                    initial = "settles" if self.initial[i].verdict == "passed" else "does not oscillate on"
                    reason = (f"validation: {v.verdict} on the {self.steps[i].label} step "
                              f"(normalized; {v.detail}), which the initial controller {initial}")
                    break
            out.append(reason)
        return out

    def continue_after(self, history) -> None:
        """Start the screen after the recorded evaluations ``history`` (a resume, or none: a fresh run).

        The screen's only state is the incumbent: the lowest objective of the evaluations so far
        that did not fail (a validated candidate that passed became it; one that failed is a
        failed run; one not validated was above it), so it follows from the records alone.
        """
        self._incumbent = min((float(r.objective) for r in history if not r.failed), default=math.inf)

    def screen(self, thetas: np.ndarray, objectives: Sequence[float | None]) -> list[str | None]:
        """The tuner's check of the next evaluations, in order: a reason for each candidate to penalize.

        Only a candidate that would become the incumbent (its ``objective`` below every earlier
        candidate's that was not penalized; ``None``: a failed run) is validated: only those can
        end as the design's result, and a validation simulation costs about one evaluation (on a
        long scenario, twice its time). The rule reads the evaluations in order only, so a resume
        that re-simulates the recorded ones in one batch penalizes exactly the candidates the
        interrupted run did.
        """
        thetas = np.asarray(thetas, float)
        reasons: dict[int, str | None] = {}
        out: list[str | None] = [None] * len(objectives)
        for i, J in enumerate(objectives):
            if J is None or J >= self._incumbent:
                continue
            if i not in reasons:
                # Simulated together: this candidate and the later running minima below the incumbent,
                # the ones validated next if none of them fails (a resume's whole log: a handful, not all).
                batch, best = [], self._incumbent
                for k in range(i, len(objectives)):
                    Jk = objectives[k]
                    if Jk is not None and Jk < best and k not in reasons:
                        batch.append(k)
                        best = Jk
                reasons.update(zip(batch, self.failure_reasons(thetas[batch])))
            out[i] = reasons[i]
            if out[i] is None:
                self._incumbent = J
        return out

    def record(self, theta_best, *, penalized: bool) -> dict[str, Any]:
        """The evidence's ``validation`` section: each step with both controllers' verdicts."""
        best = self.verdicts_of(self.engine.simulate(theta_best))
        rows = [{"channel": s.channel, "signal": s.signal, "step_n": s.step_n, "initial": a.as_dict(),
                 "optimized": b.as_dict()} for s, a, b in zip(self.steps, self.initial, best)]
        return {
            "step_factor": VALIDATION_STEP_FACTOR, "band_fraction": self.band_fraction,
            "segment_length": (self.steps[0].stop - self.steps[0].start) * self.engine.settings.dt_control_s
            if self.steps else None,
            "tuner_penalizes": penalized, "steps": rows, "notices": list(self.notices),
            "optimized_passed": sum(b.verdict == "passed" for b in best),
            # steps the optimized controller oscillates on or loses where the initial one does neither
            "optimized_worse": sum(b.verdict in PENALIZED and a.verdict not in PENALIZED
                                   for a, b in zip(self.initial, best)),
            "optimized_flagged": [f"{s.label}: {b.verdict}" for s, b in zip(self.steps, best)
                                  if b.verdict != "passed"],
        }
