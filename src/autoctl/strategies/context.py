"""The API that strategy modules (generated or hand-written) call.

A strategy's entry function receives a :class:`StrategyContext` as its first argument. The context
describes the plant (channel names, units, nominal values, normalized ranges) and offers the library's
analysis tools, all running through the one closed-loop engine, all taking and returning plain Python
data (floats, lists, dicts) so that strategy code stays small and needs no NumPy:

* ``probe_gains(...)``: finite-horizon held-step gain matrices ``G_u`` (CV × MV) and ``G_d`` (CV × disturbance);
* ``held_step_response(channel, step_n, horizon_s)``: an open-loop response;
* ``relative_gain_array(G)``, ``niederlinski_index(G, pairing)``, ``rga_pairing(G)``;
* ``static_feedforward(G_u, G_d, pairs)``: steady-state inversion rules ``u_ff = u_nom - G_u^-1 G_d (d - d_nom)``;
* ``dynamic_feedforward(pairs, auto)``: whether a single loop's one measured disturbance needs a
  lead-lag feedforward instead (:mod:`autoctl.analysis.feedforward`), and its settings;
* ``simc_pi(cv, mv, ...)``: SIMC PI gains fitted from the probe response of one pair;
* ``linear_gains()``: steady-state (or, for integrating plants, finite-horizon) gains of the linearization;
* ``auto_pi(pairs, decoupler=None, step_n=0.1)``: initial gains from the plant (SIMC / unstable rule,
  multi-loop detuning, PID for a channel with two unstable poles), with each loop's closed-loop time
  constant taken from its settling goal where the design has one; with a decoupler, on the decoupled
  plant; tuned on the whole linearization where loop interaction leaves the rules' closed loop far
  slower than its loops were designed for;
* ``loop_structures(spec)``: each loop's structure for the design's goals (PID where only a PID meets
  them), with the reasons, chosen once in the strategy;
* ``static_decoupler(pairs)``: whether the pairing needs a static decoupler and which
  (:mod:`autoctl.analysis.decoupling`); ``mid_ranging(pairs)``: whether a loop's fast MV needs a
  valve-position loop on a spare, slow one; ``cascade(pairs, auto)``: whether a loop needs an inner
  loop on a secondary measurement (:mod:`autoctl.analysis.cascade`);
* ``design_goals`` and ``settling_window(cv)``: the design's goals (:mod:`autoctl.goals`), as data;
* ``closed_loop_step_probe(spec, cv, step_n, horizon_s)`` and ``settling_time(spec, cv, ...)``;
* ``linear_settling_time(spec, cv, ...)`` and ``settling_probe_plan(spec, steps_n, ...)``: the settling the
  linearized closed loop predicts, and the settling probe's windows from it (work bounded);
* ``step_test_scenario(t_block_s, ...)``: the paper's scenario as a dict.

Inside the sandbox the context is built by :func:`make_context` from the plant description the
parent sends (the model file's text; the child never opens a path); in-process (hand-written strategies) use :meth:`StrategyContext.from_plant`.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..analysis.interaction import niederlinski_index as _ni
from ..analysis.interaction import relative_gain_array as _rga
from ..analysis.interaction import rga_pairing as _rga_pairing
from ..analysis.probes import ProbeSettings, held_step_response, step_gain_matrix
from ..analysis.pi_rules import auto_pi_gains
from ..analysis.simc import fit_step_response, simc_pi
from ..analysis.timescales import analyze_dynamics, linear_gain_matrices
from ..controller.spec import ControllerSpec
from ..errors import DesignError
from ..evidence.jsonable import jsonable, plain
from ..simulation.scenario import step_test_scenario
from .closed_loop_tools import ClosedLoopTools
from .structure_tools import StructureTools

__all__ = ["StrategyContext", "make_context"]


class StrategyContext(ClosedLoopTools, StructureTools):
    """What a strategy sees of the plant, and the tools it may call (see the module docstring; the
    closed-loop tools are :class:`~autoctl.strategies.closed_loop_tools.ClosedLoopTools`, the structure
    rules :class:`~autoctl.strategies.structure_tools.StructureTools`)."""

    def __init__(self, plant, *, dt_control_s: float = 0.25, rk4_substeps: int = 4,
                 design_goals: Mapping[str, Any] | None = None) -> None:
        self._plant = plant
        self._dt = float(dt_control_s)
        self._rk4 = int(rk4_substeps)
        self._probe_cache: dict = {}
        self._dynamics = None
        self._goals = None
        if design_goals:
            from ..goals.spec import DesignGoals

            self._goals = DesignGoals.model_validate(dict(design_goals))

    @classmethod
    def from_plant(cls, plant, *, dt_control_s: float = 0.25, rk4_substeps: int = 4,
                   design_goals: Mapping[str, Any] | None = None) -> "StrategyContext":
        return cls(plant, dt_control_s=dt_control_s, rk4_substeps=rk4_substeps, design_goals=design_goals)

    # ------------------------------------------------------------------ description
    @property
    def name(self) -> str:
        return self._plant.name

    @property
    def cv_names(self) -> list[str]:
        return [c.name for c in self._plant.cvs]

    @property
    def mv_names(self) -> list[str]:
        return [c.name for c in self._plant.mvs]

    @property
    def disturbance_names(self) -> list[str]:
        return [c.name for c in self._plant.disturbances]

    @property
    def dt_control_s(self) -> float:
        return self._dt

    @property
    def time_unit(self) -> str:
        return self._plant.time_unit

    @property
    def constants(self) -> dict[str, float]:
        return dict(self._plant.constants)

    def describe(self) -> dict:
        """Every channel with role, unit, nominal (physical and normalized) and normalized range."""
        out = {}
        for c in self._plant.channels:
            out[c.name] = {
                "role": c.role,
                "unit": c.unit,
                "nominal": c.nominal,
                "nominal_n": c.nominal_n,
                "range_n": list(c.bounds_n) if c.bounds_n is not None else [0.0, 1.0],
                "description": c.description,
            }
        return out

    # ------------------------------------------------------------------ goals
    @property
    def design_goals(self) -> dict:
        """The design's goals as JSON data (the :class:`~autoctl.goals.spec.DesignGoals` fields set), or ``{}``."""
        return {} if self._goals is None else plain(self._goals.model_dump(mode="json", exclude_defaults=True))

    def settling_window(self, cv: str) -> dict:
        """``{"min", "max", "band_percent"}`` of CV ``cv``'s settling goal (model time unit; ``None`` where
        unset), after merging ``all_cvs``; ``{}`` when the CV has no settling goal."""
        goals = None if self._goals is None else self._goals.for_cv(cv)
        if goals is None or (goals.settling_time_max is None and goals.settling_time_min is None):
            return {}
        return {"min": goals.settling_time_min, "max": goals.settling_time_max,
                "band_percent": goals.settling_band_percent}

    def _settling_windows(self) -> dict:
        return {cv: (w["min"], w["max"]) for cv in self.cv_names if (w := self.settling_window(cv))}

    # ------------------------------------------------------------------ open-loop analysis
    def probe_gains(
        self,
        step_n: float = ProbeSettings.step_n,
        max_horizon_s: float = ProbeSettings.max_horizon_s,
        max_excursion_n: float = ProbeSettings.max_excursion_n,
        settle_fraction: float = ProbeSettings.settle_fraction,
    ) -> dict:
        """Finite-horizon held-step gains (normalized): ``{"G_u", "G_d", "horizon_s", "integrating", "settings"}``."""
        settings = ProbeSettings(step_n, max_horizon_s, max_excursion_n, settle_fraction, self._dt)
        probe = self._probe(settings)
        return {
            "G_u": plain(probe.G_u),
            "G_d": plain(probe.G_d),
            "horizon_s": probe.horizon_s,
            "integrating": plain(probe.integrating_u),
            "settings": settings.as_dict(),
        }

    def _probe(self, settings: ProbeSettings):
        if settings not in self._probe_cache:
            self._probe_cache[settings] = step_gain_matrix(self._plant, settings, rk4_substeps=self._rk4)
        return self._probe_cache[settings]

    def held_step_response(self, channel: str, step_n: float, horizon_s: float) -> dict:
        """Open-loop response to a held step on an MV or disturbance: ``{"t", "y_n": {cv: [...]}}``."""
        r = held_step_response(self._plant, channel, step_n, horizon_s, dt_control_s=self._dt, rk4_substeps=self._rk4)
        return {"t": plain(r.t), "y_n": {n: plain(r.y_n[:, i]) for i, n in enumerate(r.cv_names)}}

    def _linear_dynamics(self):
        if self._dynamics is None:
            self._dynamics = analyze_dynamics(self._plant)
        return self._dynamics

    def linear_gains(self) -> dict:
        """Gains from the linearization at the nominal point (normalized), for RGA and feedforward.

        ``{"G_u", "G_d", "method", "horizon_s", "open_loop_unstable", "eigenvalues"}``: steady-state
        gains ``-C A^-1 B + D`` when ``A`` is non-singular (``method="steady_state"``, also for unstable
        plants), else the exact step gains at the horizon where the self-regulating modes have settled
        (``method="finite_horizon"``, integrating plants).
        """
        return plain(linear_gain_matrices(self._linear_dynamics()))

    def _decoupled_linear(self, pairs, decoupler):
        """The linearization seen by the loops through ``decoupler`` (a spec ``decoupler`` entry or None)."""
        from ..controller.decoupler import StaticDecoupler, input_mixing

        linear = self._linear_dynamics().linear
        if not decoupler:
            return linear
        dec = decoupler if isinstance(decoupler, StaticDecoupler) else StaticDecoupler.model_validate(dict(decoupler))
        return linear.with_input_mixing(input_mixing(dec, [p["mv"] for p in pairs], self.mv_names))

    def auto_pi(self, pairs, decoupler=None, step_n: float = 0.1) -> dict:
        """Initial PI gains from the plant for the pairing ``pairs`` (``[{"cv", "mv"}]``), detuned until the
        linearized loop with all loops closed is stable (see :mod:`autoctl.analysis.pi_rules`). With a
        ``decoupler`` (the spec's entry, e.g. ``static_decoupler(pairs)["spec"]``) the rules see the
        decoupled plant ``G D``, whose channels the loops then close.

        Where the rules' design has not served (loop interaction: a closed-loop mode an order of magnitude
        slower than the rules' integral times), the gains are tuned on the whole linearization
        (:mod:`autoctl.analysis.structured_design`, ``step_n`` the scenario's set-point step, which bounds the
        MV moves) and adopted when better: ``"method": "structured"``, the rules' design under ``"rules"``.

        Returns ``{"loops": [{"cv", "mv", "sign", "kp", "ki", "tau_c", "model"}], "detune_factor", "closed_loop"}``.
        Raises DesignError when no decentralized PI from the rules stabilizes the plant.
        """
        dyn = self._linear_dynamics()
        linear = self._decoupled_linear(pairs, decoupler)
        try:
            out = auto_pi_gains(linear, [dict(p) for p in pairs], dt=self._dt, cv_names=self.cv_names,
                                mv_names=self.mv_names, describe=dyn.describe(), slow_time=dyn.slow_time,
                                settling_windows=self._settling_windows(),
                                state_names=[x.name for x in self._plant.states],
                                disturbance_names=self.disturbance_names)
        except DesignError as refusal:
            if "cannot reach" in str(refusal):  # an unstable mode no loop reaches: no structure helps
                raise
            # PI cannot; where some loops' channels need derivative action, PID on those can.
            out = self._auto_pid(linear, pairs, refusal)
        if decoupler:  # the rules designed the loops on the decoupled plant G D, whose channels they close
            return jsonable(out)
        return jsonable(self._structured(dyn, pairs, out, step_n))

    def _structured(self, dyn, pairs, rules: dict, step_n: float) -> dict:
        """:func:`autoctl.analysis.structured_design.improve_rules_design` for this plant; not where the design
        has settling goals: they set the loops' closed-loop time constants, which the structured cost (the
        fastest response within the margins) has no place for."""
        from ..analysis.structured_design import improve_rules_design

        if self._settling_windows():
            return rules

        steps = (getattr(self._plant, "control", None) or {}).get("setpoint_steps") or {}
        return improve_rules_design(dyn.linear, pairs, rules, dt=self._dt, cv_names=self.cv_names,
                                    mv_names=self.mv_names, state_names=[x.name for x in self._plant.states],
                                    disturbance_names=self.disturbance_names, slow_time=dyn.slow_time,
                                    mv_room=self.mv_room(),
                                    step_n=max([float(step_n)] + [abs(float(v)) for v in steps.values()]))

    def _auto_pid(self, linear, pairs, refusal: DesignError) -> dict:
        """PID by the placement rule on the channels with two unstable poles, PI by the rules on the rest
        (:func:`autoctl.analysis.pid_rules.mixed_pid_gains`), else ``refusal``.

        Each PID loop dict carries ``kd``, ``derivative_filter_s``, ``structure`` and ``reason`` on top of
        the PI keys; ``closed_loop`` is the sampled loop with every loop closed.
        """
        from ..analysis.pid_rules import mixed_pid_gains

        return mixed_pid_gains(linear, [dict(p) for p in pairs], dt=self._dt, cv_names=self.cv_names,
                               mv_names=self.mv_names, refusal=refusal, settling_windows=self._settling_windows())

    def relative_gain_array(self, G) -> list[list[float]]:
        return plain(_rga(np.asarray(G, float)))

    def niederlinski_index(self, G, pairing) -> float:
        return float(_ni(np.asarray(G, float), list(pairing)))

    @property
    def pinned_pairing(self) -> dict[str, str]:
        """``{cv: mv}`` pairs the user pinned (``MODEL_METADATA.control.pairing``); ``{}`` when none."""
        return dict((getattr(self._plant, "control", None) or {}).get("pairing") or {})

    def mv_room(self) -> list[float]:
        """Per MV, the normalized room around its nominal: ``min(u_nom - lower, upper - u_nom)``."""
        out = []
        for m in self._plant.mvs:
            lo, hi = m.bounds_n if m.bounds_n is not None else (0.0, 1.0)
            out.append(float(max(0.0, min(m.nominal_n - lo, hi - m.nominal_n))))
        return out

    def select_inputs(self, G) -> dict:
        """Input selection for a plant with more MVs than CVs, or with pinned pairs
        (:func:`autoctl.analysis.input_selection.select_inputs`): ``{"pairing": [mv index per cv],
        "spare_mvs", "candidates", "reason", "rga", "niederlinski_index"}``, the RGA and index those of
        the chosen square subsystem (columns in CV order, so the paired gains are its diagonal)."""
        from ..analysis.input_selection import select_inputs

        G = np.asarray(G, float)
        try:
            out = select_inputs(G, self.cv_names, self.mv_names, mv_room=self.mv_room(), pinned=self.pinned_pairing)
        except ValueError as exc:
            raise DesignError(f"{exc}. Pin a pairing (MODEL_METADATA.control.pairing) or add MVs.") from None
        sub = G[:, out["pairing"]]
        out["rga"] = plain(_rga(sub)) if sub.shape[0] > 1 else [[1.0]]
        out["niederlinski_index"] = float(_ni(sub, list(range(sub.shape[0])))) if sub.shape[0] > 1 else 1.0
        return plain(out)

    def rga_pairing(self, G) -> dict:
        """``{"pairing": [mv index per cv], "rga", "score", "niederlinski_index"}``."""
        pairing, evidence = _rga_pairing(np.asarray(G, float))
        return plain({"pairing": pairing, **evidence})

    # ------------------------------------------------------------------ controller design helpers
    def loop_structures(self, spec) -> dict:
        """Each loop's structure for the design's goals, chosen once, here in the strategy.

        ``spec`` is the controller spec as built so far (``{"loops", "parameters"}``, optionally
        ``"decoupler"``). A PI loop becomes PID where its channel has two unstable poles, where no PI
        candidate meets its CV's goals on the sampled linearized channel while a PID does, or where
        the channel has a lightly damped pole pair (:func:`autoctl.goals.design_stage.controller_structure`);
        the PID candidate's gains become its initial gains. Returns ``{"loops", "parameters",
        "structure_choices"}`` (one ``{"cv", "mv", "structure", "reason"}`` per loop, for the spec's
        ``structure_choices``). Without goals only the channel rules apply (two unstable poles, a lightly
        damped pair). A loop of another structure than PI (a lead-lag, a PID) is kept as it is.
        """
        from ..goals.design_stage import controller_structure
        from ..goals.spec import DesignGoals

        given = ControllerSpec.model_validate({key: spec[key] for key in ("loops", "parameters", "decoupler")
                                               if spec.get(key) is not None})
        goals = self._goals if self._goals is not None else DesignGoals()
        chosen, record = controller_structure(goals, given, self._plant, self._dt,
                                              linear=self._linear_dynamics().linear)
        data = chosen.model_dump(mode="json")
        return jsonable({"loops": data["loops"], "parameters": data["parameters"],
                         "structure_choices": [{"cv": lp.cv, "mv": lp.mv, "structure": lp.structure, "reason": r["reason"]}
                                               for lp, r in zip(chosen.loops, record)]})

    def dynamic_feedforward(self, pairs, auto: dict | None = None) -> dict | None:
        """The lead-lag feedforward of a design with one loop and one measured disturbance that moves its
        CV, where the two channels' time constants differ by ``LEADLAG_TIME_RATIO`` or more
        (:func:`autoctl.analysis.feedforward.leadlag_feedforward`); ``auto`` (``auto_pi``'s result) keeps
        a PID loop as it is. ``{"loop", "disturbance", "feedforward_sign", "lead_time_s", "lag_time_s",
        "kff", "reason"}``, or None where the static feedforward stays (also with several loops, whose
        static rule inverts the whole gain matrix, and several disturbances on the CV).
        """
        from ..analysis.feedforward import leadlag_feedforward

        if len(pairs) != 1 or not self._plant.disturbances:
            return None
        if auto is not None and "kd" in auto["loops"][0]:
            return None
        dynamics = self._linear_dynamics()
        i, j = self.cv_names.index(pairs[0]["cv"]), self.mv_names.index(pairs[0]["mv"])
        G_d = np.asarray(linear_gain_matrices(dynamics)["G_d"], float)
        top = float(np.max(np.abs(G_d), initial=0.0))
        moving = [k for k in range(G_d.shape[1]) if top > 0 and abs(G_d[i, k]) > 1e-6 * top]
        if len(moving) != 1 or not self._plant.disturbances[moving[0]].measured:
            return None
        choice = leadlag_feedforward(dynamics.linear, i, j, moving[0], dt=self._dt)
        if not choice.pop("chosen"):
            return None
        return plain({"loop": 0, "disturbance": self.disturbance_names[moving[0]], **choice})

    def static_feedforward(self, G_u, G_d, pairs) -> list[dict]:
        """Steady-state-inversion feedforward rules, one per MV, as normalized-coordinate expressions.

        ``u_ff = u_nom - G_u^-1 G_d (d - d_nom)``; ``pairs`` (the pairing, ``[{"cv", "mv"}]``) fixes
        the order of rules. Returns ``[]`` for a plant without measured disturbances.
        """
        if not self._plant.disturbances:
            return []
        G_u = np.asarray(G_u, float)
        # An unmeasured disturbance has no signal to feed forward: its column is left out.
        G_d = np.asarray(G_d, float) * np.array([1.0 if d.measured else 0.0 for d in self._plant.disturbances])
        mv_order = [p["mv"] for p in pairs]
        if G_u.shape[0] == G_u.shape[1]:
            F = -np.linalg.solve(G_u, np.asarray(G_d, float))
        else:  # spare MVs stay at nominal: invert the paired square subsystem only
            cols = [self.mv_names.index(p["mv"]) for p in pairs]
            rows = [self.cv_names.index(p["cv"]) for p in pairs]
            F = np.zeros((len(self.mv_names), np.asarray(G_d).shape[1]))
            F[cols, :] = -np.linalg.solve(G_u[np.ix_(rows, cols)], np.asarray(G_d, float)[rows, :])
        rules = []
        for mv in mv_order:
            j = self.mv_names.index(mv)
            terms = [f"{mv}_nom"]
            for k, d in enumerate(self.disturbance_names):
                if abs(F[j, k]) > 1e-12:
                    terms.append(f"({float(F[j, k])!r})*({d} - {d}_nom)")
            rules.append({
                "mv": mv,
                "expression": " + ".join(terms),
                "coordinates": "normalized",
                "description": "static feedforward by steady-state inversion of the probed gains",
            })
        return rules

    def simc_pi(
        self, cv: str, mv: str, step_n: float = ProbeSettings.step_n, max_horizon_s: float = ProbeSettings.max_horizon_s,
        tau_c_s: float | None = None,
    ) -> dict:
        """SIMC PI gains for the pair (cv, mv) from its held-step probe: ``{"kp", "ki", "model", ...}``."""
        probe = self._probe(ProbeSettings(step_n=step_n, max_horizon_s=max_horizon_s, dt_control_s=self._dt))
        i, j = self.cv_names.index(cv), self.mv_names.index(mv)
        up, down = probe.responses[mv]
        k_end = int(round(probe.horizon_s / self._dt))
        y = (up.y_n[: k_end + 1, i] - down.y_n[: k_end + 1, i]) / 2
        fit = fit_step_response(up.t[: k_end + 1], y, step_n, integrating=bool(probe.integrating_u[i, j]), dt_s=self._dt)
        gains = simc_pi(fit, dt_control_s=self._dt, tau_c_s=tau_c_s)
        gains["model"] = {"kind": fit.kind, "gain": fit.gain, "time_constant_s": fit.time_constant_s, "dead_time_s": fit.dead_time_s}
        return gains

    # ------------------------------------------------------------------ scenario tools
    def step_test_scenario(self, t_block_s: float, step_n: float = 0.1, settling_times_s: dict | None = None,
                           offsets_n: dict | None = None) -> dict:
        """The paper's scenario (each set-point and disturbance +step, back, -step, back) as a dict;
        ``offsets_n`` (``{cv: [first, second]}``, from :meth:`reachable_steps`) replaces a CV's two steps."""
        sc = step_test_scenario(self._plant, t_block_s, step_n=step_n, dt_control_s=self._dt,
                                settling_times_s=settling_times_s,
                                offsets_n={k: (float(v[0]), float(v[1])) for k, v in (offsets_n or {}).items()})
        return sc.model_dump(mode="json")

    def reachable_steps(self, pairs, step_n: float = 0.1) -> dict:
        """Per paired CV, set-point steps that can be held at steady state within the MV bounds
        (:func:`autoctl.analysis.reachability.reachable_offsets`): ``{cv: {"offsets": [first, second],
        "requested", "notice"}}``; ``MODEL_METADATA.control.setpoint_steps`` sets a CV's step size.

        Raises DesignError when no step of a CV, either way, can be held (naming a near-zero gain).
        """
        from ..analysis.reachability import reachable_offsets

        pairs = [dict(p) for p in pairs]
        G = np.asarray(linear_gain_matrices(self._linear_dynamics())["G_u"], float)
        gains = {p["cv"]: float(G[self.cv_names.index(p["cv"]), self.mv_names.index(p["mv"])]) for p in pairs}
        steps = (getattr(self._plant, "control", None) or {}).get("setpoint_steps") or {}
        out = reachable_offsets(self._plant, pairs, step_n, steps=steps, gains=gains)
        for cv, entry in out.items():
            if entry["offsets"] is None:
                raise DesignError(f"{entry['notice']}. Set a step the plant can hold (MODEL_METADATA.control."
                                  f"setpoint_steps.{cv}), or move the nominal operating point away from the extremum.")
        return plain(out)


def make_context(plant: Mapping[str, Any] | None) -> Any:
    """Build the strategy context inside the sandbox from the plant description the parent sent.

    ``{"description", "dt_control_s", "rk4_substeps"}``: the contract as data (numbers and serialized CasADi
    functions, :mod:`autoctl.plant.description`), so the model file is not executed again; or,
    for a NumPy-only model, ``{"source", "filename", "dt_control_s", "solve_steady_state"}``: the
    file's text, read by the parent from the one file it names and executed here. Nothing is read
    from a path. ``None`` gives an empty namespace (tests of the sandbox itself).
    """
    if not plant:
        from types import SimpleNamespace

        return SimpleNamespace()
    from ..plant.transport import ChildPlant

    plant = ChildPlant.model_validate(plant, strict=False)  # JSON from the parent, checked field by field
    if plant.description is not None:
        from ..plant.description import plant_from_description

        contract = plant_from_description(plant.description)
    else:
        from ..plant.adapter import load_plant_text

        contract = load_plant_text(plant.source, plant.filename,
                                   solve_steady_state=plant.solve_steady_state).controlled_part()
    return StrategyContext(contract, dt_control_s=plant.dt_control_s, rk4_substeps=plant.rk4_substeps,
                           design_goals=plant.design_goals)
