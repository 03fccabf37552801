"""run_design_generation end to end with the template backend, hand-written strategies and scripts.

The template designs come from :func:`support.modules.template_design` (one generation per plant
and preset per test process), so these tests check the outcome rather than re-generate it.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np
import pytest

from autoctl.analysis.interaction import relative_gain_array
from autoctl.analysis.linear import linearize
from autoctl.backends.scripted import ScriptedBackend
from autoctl.backends.template import TemplateBackend
from autoctl.controller.spec import ControllerSpec
from autoctl.errors import GenerationError, UserInputError
from autoctl.strategies.pairing import PairingResult
from autoctl.generation.pipeline import run_design_generation, strip_code_fence
from autoctl.strategies.base import DesignOptions
from autoctl.strategies import DESIGN_TASKS, PairingStrategy
from autoctl.simulation.scenario import Scenario
from autoctl.strategies.context import StrategyContext
from support.modules import (
    SYNTAX_ERROR_PAIRING,
    TASK_NAMES,
    example_plant,
    prompt_metadata,
    template_design,
)

DESIGNS = [("gas_preheater", "paper"), ("gas_preheater", "simc"), ("quadruple_tank", "paper"), ("quadruple_tank", "simc")]


def sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


# ---------------------------------------------------------------------- template designs
@pytest.mark.parametrize(("plant_name", "preset"), DESIGNS)
def test_template_backend_produces_validated_artifacts(plant_name, preset):
    design = template_design(plant_name, preset)
    out = design.outcome

    assert isinstance(out.pairing, PairingResult)
    assert isinstance(out.controller_spec, ControllerSpec)
    assert isinstance(out.scenario, Scenario)
    # One first-time, successful template attempt per task, in task order.
    assert [(a.task, a.attempt, a.ok, a.cached, a.backend) for a in out.attempts] == [
        (task, 1, True, False, "template") for task in TASK_NAMES
    ]
    assert all(a.error_stage is None and a.error_reason is None for a in out.attempts)
    # One sandbox worker served every strategy of the design, each job timed in the record.
    assert [a.sandbox_worker for a in out.attempts] == [1] * len(TASK_NAMES)
    assert all(a.sandbox_job_time_s is not None and a.sandbox_startup_time_s is not None for a in out.attempts)
    assert [r.task_name for r in design.requests] == list(TASK_NAMES)
    # The validated modules are written under their task's target name, and their hashes recorded.
    for task in DESIGN_TASKS:
        path = Path(out.modules[task.name])
        assert path == design.workdir / task.target_module
        assert out.module_hashes[task.name] == sha256(path.read_text(encoding="utf-8"))
        assert (design.workdir / "attempts" / f"{path.stem}.attempt1.py").read_text() == path.read_text()
    assert set(out.prompt_hashes) == set(TASK_NAMES)
    # Initial gains: the paper's conservative preset, or SIMC gains fitted per loop.
    for i in range(len(out.controller_spec.loops)):
        kp = out.controller_spec.parameters[out.controller_spec.parameter_index(i, "kp")].initial
        ki = out.controller_spec.parameters[out.controller_spec.parameter_index(i, "ki")].initial
        if preset == "paper":
            assert (kp, ki) == (1.0, 0.001)
        else:
            assert kp > 0 and ki > 0 and (kp, ki) != (1.0, 0.001)
    assert out.controller_spec.anti_windup.kind == "clamping"


@pytest.mark.parametrize("preset", ["paper", "simc"])
def test_gas_preheater_pairs_pressure_with_outflow_and_temperature_with_heat(preset):
    out = template_design("gas_preheater", preset).outcome

    assert [(p.cv, p.mv) for p in out.pairing.pairs] == [("P", "m_out"), ("T", "Q")]
    assert [(lp.cv, lp.mv, lp.sign) for lp in out.controller_spec.loops] == [("P", "m_out", -1), ("T", "Q", 1)]
    # The paired relative gains are near 1 and the pairing is integrity-stable.
    rga = np.asarray(out.pairing.rga)
    assert rga[0, 0] == pytest.approx(rga[1, 1]) and 0.9 < rga[0, 0] < 1.2
    assert 0 < out.pairing.niederlinski_index <= 1
    # Both measured disturbances get a feedforward rule on the paired MVs.
    assert [r.mv for r in out.controller_spec.feedforward] == ["m_out", "Q"]


@pytest.mark.parametrize("preset", ["paper", "simc"])
def test_quadruple_tank_minimum_phase_pairs_diagonally(preset):
    out = template_design("quadruple_tank", preset).outcome

    assert [(p.cv, p.mv) for p in out.pairing.pairs] == [("y1", "v1"), ("y2", "v2")]
    assert [lp.sign for lp in out.controller_spec.loops] == [1, 1]
    rga = np.asarray(out.pairing.rga)
    assert rga[0, 0] > 1 and rga[0, 1] < 0  # strong interaction; the off-diagonal pairing is ruled out
    assert out.controller_spec.feedforward == []  # no measured disturbances
    assert out.pairing.disturbance_gain_matrix == [[], []]


@pytest.mark.parametrize("plant_name", ["gas_preheater", "quadruple_tank"])
def test_pairing_evidence_is_probed_and_matches_the_linearization(plant_name):
    """The RGA is computed from held-step probes; a linearization at the probe horizon agrees."""
    plant = example_plant(plant_name)
    pairing = template_design(plant_name).outcome.pairing
    G = np.asarray(pairing.gain_matrix)
    G_lin = linearize(plant).step_gain(pairing.probe_horizon_s)

    np.testing.assert_allclose(G, G_lin, rtol=1e-3)
    np.testing.assert_allclose(pairing.rga, relative_gain_array(G), rtol=1e-12)
    np.testing.assert_allclose(pairing.rga, relative_gain_array(G_lin), atol=1e-3)
    if plant.disturbances:
        G_d_lin = linearize(plant).step_gain(pairing.probe_horizon_s, inputs="disturbance")
        np.testing.assert_allclose(pairing.disturbance_gain_matrix, G_d_lin, rtol=1e-3)
    assert pairing.probe == {"step_n": 0.01, "max_horizon_s": 600.0, "max_excursion_n": 0.2,
                             "settle_fraction": 0.02, "dt_control_s": 0.25}


@pytest.mark.parametrize(("plant_name", "preset", "n_segments"),
                         [("gas_preheater", "paper", 16), ("gas_preheater", "simc", 16),
                          ("quadruple_tank", "paper", 8), ("quadruple_tank", "simc", 8)])
def test_scenario_settles_and_has_four_segments_per_channel(plant_name, preset, n_segments):
    plant = example_plant(plant_name)
    scenario = template_design(plant_name, preset).outcome.scenario

    assert len(scenario.segments) == n_segments
    assert set(scenario.settling_times_s) == {c.name for c in plant.cvs}
    assert all(np.isfinite(v) and v > 0 for v in scenario.settling_times_s.values())
    # T_block = the slowest measured settling time (on the 0.25 s grid, rounded up).
    slowest = max(scenario.settling_times_s.values())
    assert slowest <= scenario.t_block_s < slowest + 0.25
    assert scenario.duration_s == pytest.approx(n_segments * scenario.t_block_s)
    # Each set-point, then each disturbance: +0.1, back, -0.1, back, one block each.
    channels = [c for c in plant.cvs] + [c for c in plant.disturbances]
    expected = [(c.name, round(c.nominal_n + off, 12)) for c in channels for off in (0.1, 0.0, -0.1, 0.0)]
    assert [(e.channel, round(e.value_n, 12)) for e in scenario.events] == expected
    assert [e.time_s for e in scenario.events] == pytest.approx([k * scenario.t_block_s for k in range(n_segments)])
    np.testing.assert_allclose([(s.start_s, s.end_s) for s in scenario.segments],
                               [(k * scenario.t_block_s, (k + 1) * scenario.t_block_s) for k in range(n_segments)])


def test_scenario_settling_times_are_reproduced_in_process():
    """The sandboxed scenario module and the in-process strategy API measure the same settling."""
    plant = example_plant("gas_preheater")
    out = template_design("gas_preheater").outcome
    ctx = StrategyContext.from_plant(plant)
    for cv, settled_s in out.scenario.settling_times_s.items():
        event = ctx.settling_time(out.controller_spec, cv, step_n=0.1)
        assert event["settled_s"] == settled_s
        assert event["departed_s"] < event["settled_s"]


# ---------------------------------------------------------------------- hand-written strategies
def test_hand_written_pairing_strategy_is_used_and_validated(tmp_path):
    plant = example_plant("gas_preheater")
    calls = []

    def select_pairing(ctx):
        calls.append(ctx)
        probe = ctx.probe_gains()
        return {
            "pairs": [{"cv": "T", "mv": "Q"}, {"cv": "P", "mv": "m_out"}],  # out of CV order
            "gain_matrix": probe["G_u"],
            "disturbance_gain_matrix": probe["G_d"],
            "rga": [[0.0, 0.0], [0.0, 0.0]],  # wrong on purpose: evidence is recomputed, not trusted
            "niederlinski_index": -5.0,
            "probe": probe["settings"],
            "probe_horizon_s": probe["horizon_s"],
            "rationale": "hand-written",
        }

    backend = TemplateBackend()
    out = run_design_generation(plant, backend, workdir=tmp_path, metadata=prompt_metadata(plant),
                                strategies={"pairing": select_pairing})
    reference = template_design("gas_preheater").outcome

    assert len(calls) == 1 and isinstance(calls[0], StrategyContext)
    assert out.pairing.rationale == "hand-written"
    assert [(p.cv, p.mv) for p in out.pairing.pairs] == [("P", "m_out"), ("T", "Q")]  # put in CV order
    assert out.pairing.rga == reference.pairing.rga
    assert out.pairing.niederlinski_index == pytest.approx(reference.pairing.niederlinski_index)
    assert out.attempts[0].task == "pairing" and out.attempts[0].backend == "hand-written" and out.attempts[0].ok
    assert [r.task_name for r in backend.requests] == ["controller_spec", "scenario"]
    assert "pairing" not in out.modules
    assert out.controller_spec == reference.controller_spec


def test_invalid_hand_written_strategy_is_a_user_error(tmp_path):
    plant = example_plant("gas_preheater")

    def select_pairing(ctx):
        return {"pairs": [{"cv": "P", "mv": "m_out"}, {"cv": "T", "mv": "m_out"}], "gain_matrix": [],
                "rga": [], "niederlinski_index": 0.0, "probe": {}, "probe_horizon_s": 1.0}

    backend = ScriptedBackend([])
    with pytest.raises(UserInputError, match=r"strategies\['pairing'\].*\[semantics\].*one-to-one"):
        run_design_generation(plant, backend, workdir=tmp_path, metadata={}, strategies={"pairing": select_pairing})
    with pytest.raises(UserInputError, match="callable"):
        run_design_generation(plant, backend, workdir=tmp_path, metadata={}, strategies={"pairing": "select_pairing"})
    with pytest.raises(UserInputError, match=r"unknown task names \['tuning'\]"):
        run_design_generation(plant, backend, workdir=tmp_path, metadata={}, strategies={"tuning": select_pairing})
    assert backend.requests == []


# ---------------------------------------------------------------------- failure paths
def test_a_plant_without_a_source_file_is_refused(tmp_path):
    plant = dataclasses.replace(example_plant("gas_preheater"), source_path=None)
    with pytest.raises(UserInputError, match="source file"):
        run_design_generation(plant, ScriptedBackend([]), workdir=tmp_path, metadata={})


def test_exhausted_attempts_raise_generation_error_with_the_last_error(tmp_path):
    plant = example_plant("gas_preheater")
    seen = []
    strategies = [PairingStrategy().with_budget(max_attempts=2)]
    backend = ScriptedBackend([SYNTAX_ERROR_PAIRING, "```python\ndef other(plant):\n    return {}\n```"])

    with pytest.raises(GenerationError, match=r"'pairing': no valid module after 2 attempts; last error \[exports\]"):
        run_design_generation(plant, backend, workdir=tmp_path, metadata={}, strategies=strategies,
                              on_attempt=seen.append)

    assert [(a.attempt, a.ok, a.error_stage) for a in seen] == [(1, False, "syntax"), (2, False, "exports")]
    assert "select_pairing" in seen[1].error_reason
    # The fence was stripped before validation; every attempt is kept on disk.
    assert (tmp_path / "attempts" / "pairing_strategy.attempt2.py").read_text() == "def other(plant):\n    return {}\n"
    assert (tmp_path / "attempts" / "pairing_strategy.attempt1.py").read_text() == SYNTAX_ERROR_PAIRING
    assert not (tmp_path / "pairing_strategy.py").exists()  # nothing failed is ever promoted


def test_design_options_are_checked():
    with pytest.raises(UserInputError, match="preset"):
        DesignOptions(preset="aggressive")
    with pytest.raises(UserInputError, match="anti_windup"):
        DesignOptions(anti_windup="integrator_reset")


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("```python\nx = 1\n```", "x = 1\n"),
        ("```\nx = 1\ny = 2\n```\n", "x = 1\ny = 2\n"),
        ("  ```py\nx = 1\n  ```  ", "x = 1\n"),
        ("x = 1\n", "x = 1\n"),
        ("Here you go:\n```python\nx = 1\n```", "Here you go:\n```python\nx = 1\n```"),  # not one wrapping fence
    ],
)
def test_strip_code_fence(text, expected):
    assert strip_code_fence(text) == expected
