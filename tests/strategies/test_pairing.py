"""Semantic validation of strategy results: every bad artifact is an ArtifactRejected with a clear reason.

Each case starts from the gas preheater's valid template results (JSON data, as a sandboxed module
returns them), breaks one thing and checks the stage and the reason that goes back to the backend.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from autoctl.errors import ArtifactRejected
from autoctl.strategies.controller_spec import validate_controller_spec
from autoctl.strategies.pairing import validate_pairing
from autoctl.strategies.scenario import validate_scenario
from support.modules import example_plant, template_design


@pytest.fixture(scope="module")
def plant():
    return example_plant("gas_preheater")


@pytest.fixture(scope="module")
def outcome():
    return template_design("gas_preheater").outcome


@pytest.fixture
def pairing_raw(outcome):
    return outcome.pairing.model_dump(mode="json")


@pytest.fixture
def spec_raw(outcome):
    return outcome.controller_spec.model_dump(mode="json")


@pytest.fixture
def scenario_raw(outcome):
    return outcome.scenario.model_dump(mode="json")


def rejected(call, stage: str, reason: str) -> ArtifactRejected:
    with pytest.raises(ArtifactRejected, match=reason) as info:
        call()
    assert info.value.stage == stage, info.value
    assert str(info.value).startswith(f"[{stage}] ")
    return info.value


# ---------------------------------------------------------------------- pairing
def test_valid_pairing_is_accepted_with_recomputed_evidence(plant, pairing_raw, outcome):
    pairing_raw["pairs"] = list(reversed(pairing_raw["pairs"]))  # any order is fine ...
    pairing_raw["rga"] = [[9.0, 9.0], [9.0, 9.0]]  # ... and reported interaction measures are not trusted
    pairing_raw["niederlinski_index"] = -1.0
    result = validate_pairing(pairing_raw, plant)

    assert [(p.cv, p.mv) for p in result.pairs] == [("P", "m_out"), ("T", "Q")]  # put in CV order
    assert result.rga == outcome.pairing.rga
    assert result.niederlinski_index == pytest.approx(outcome.pairing.niederlinski_index)
    assert result.gain_matrix == outcome.pairing.gain_matrix


PAIRING_CASES = {
    "non-permutation (two CVs on one MV)": (
        lambda r: r.update(pairs=[{"cv": "P", "mv": "m_out"}, {"cv": "T", "mv": "m_out"}]),
        "semantics", r"MV 'm_out' is paired with 2 CVs \['P', 'T'\]; the pairing must be one-to-one",
    ),
    "a CV twice": (
        lambda r: r.update(pairs=[{"cv": "P", "mv": "m_out"}, {"cv": "P", "mv": "Q"}]),
        "semantics", r"CV 'P' appears more than once",
    ),
    "a CV left out": (
        lambda r: r.update(pairs=[{"cv": "P", "mv": "m_out"}]),
        "semantics", r"CVs \['T'\] have no MV; every CV needs one",
    ),
    "unknown CV": (
        lambda r: r.update(pairs=[{"cv": "level", "mv": "m_out"}, {"cv": "T", "mv": "Q"}]),
        "semantics", r"'level' is not a CV; CVs are \['P', 'T'\]",
    ),
    "unknown MV": (
        lambda r: r.update(pairs=[{"cv": "P", "mv": "valve"}, {"cv": "T", "mv": "Q"}]),
        "semantics", r"'valve' is not an MV; MVs are \['m_out', 'Q'\]",
    ),
    "fabricated gain matrix": (
        lambda r: r.update(gain_matrix=(np.asarray(r["gain_matrix"]) * 1.05).tolist()),
        "semantics", r"gain_matrix/disturbance_gain_matrix do not match held-step probes",
    ),
    "fabricated disturbance gains": (
        lambda r: r.update(disturbance_gain_matrix=[[1.0, 0.0], [0.0, 1.0]]),
        "semantics", r"do not match held-step probes of the normalized plant",
    ),
    "gain matrix of the wrong shape": (
        lambda r: r.update(gain_matrix=[[1.0, 2.0, 3.0]]),
        "semantics", r"gain_matrix has shape \(1, 3\), expected \(2, 2\)",
    ),
    "non-finite gains": (
        lambda r: r.update(gain_matrix=[[float("nan"), 1.0], [1.0, 1.0]]),
        "schema", r"non-finite number at gain_matrix\[0\]\[0\]",
    ),
    "negative relative gain": (
        lambda r: r.update(pairs=[{"cv": "P", "mv": "Q"}, {"cv": "T", "mv": "m_out"}]),
        "semantics", r"P<->Q sits on a negative relative gain \(-0\.06",
    ),
    "probe on another control interval": (
        lambda r: r["probe"].update(dt_control_s=0.5),
        "semantics", r"probe\.dt_control_s is 0\.5, the design uses 0\.25",
    ),
    "probe settings that are not settings": (
        lambda r: r.update(probe={"step": 0.01}),
        "semantics", r"probe: not valid probe settings",
    ),
    "missing field": (
        lambda r: r.pop("rga"),
        "schema", r"the returned pairing does not match its schema: rga: Field required",
    ),
    "unexpected field": (
        lambda r: r.update(confidence=0.9),
        "schema", r"confidence: Extra inputs are not permitted",
    ),
    "no pairs": (
        lambda r: r.update(pairs=[]),
        "schema", r"pairs: List should have at least 1 item",
    ),
}


@pytest.mark.parametrize("case", PAIRING_CASES)
def test_bad_pairing_is_rejected(plant, pairing_raw, case):
    mutate, stage, reason = PAIRING_CASES[case]
    mutate(pairing_raw)
    rejected(lambda: validate_pairing(pairing_raw, plant), stage, reason)


# ---------------------------------------------------------------------- controller spec
def test_valid_controller_spec_is_accepted(plant, spec_raw, outcome):
    assert validate_controller_spec(spec_raw, plant, outcome.pairing) == outcome.controller_spec


def _swap_loops(spec: dict) -> None:
    spec["loops"] = [{"cv": "P", "mv": "Q", "sign": 1}, {"cv": "T", "mv": "m_out", "sign": -1}]


def _only_first_loop(spec: dict) -> None:
    spec["loops"] = spec["loops"][:1]
    spec["parameters"] = [p for p in spec["parameters"] if p["loop"] == 0]


SPEC_CASES = {
    "sign contradicts the probed gain": (
        lambda s: s["loops"][0].update(sign=1),
        "semantics", r"loops\[0\]\.sign is 1 but the probed gain P/m_out is -19\.89\.",
    ),
    "loops differ from the pairing": (
        _swap_loops, "semantics", r"loops\[0\]: P is paired with m_out, not Q",
    ),
    "a CV without a loop": (
        _only_first_loop, "semantics", r"loops: CVs \['T'\] have no loop",
    ),
    "loop on an unknown MV": (
        lambda s: s["loops"][1].update(mv="valve"),
        "semantics", r"loops\[1\]\.mv: 'valve' is not an MV of gas_preheater",
    ),
    "feedforward calls a forbidden function": (
        lambda s: s["feedforward"][0].update(expression="__import__('os').getpid()"),
        "semantics", r"feedforward\[0\]\.expression: .*not allowed",
    ),
    "feedforward uses an unknown name": (
        lambda s: s["feedforward"][1].update(expression="Q_nom + 0.5*(inlet_flow - m_in_nom)"),
        "semantics", r"feedforward\[1\]\.expression: unknown name 'inlet_flow'",
    ),
    "feedforward that does not parse": (
        lambda s: s["feedforward"][0].update(expression="m_out_nom +"),
        "semantics", r"feedforward\[0\]\.expression: 'm_out_nom \+' is not a valid expression",
    ),
    "feedforward on an unknown MV": (
        lambda s: s["feedforward"][0].update(mv="valve"),
        "semantics", r"feedforward\[0\]\.mv: 'valve' is not an MV",
    ),
    "negative gain bound": (
        lambda s: s["parameters"][0].update(lower=-1.0),
        "schema", r"the returned controller spec does not match its schema: .*lower must be >= 0",
    ),
    "one MV in two loops": (
        lambda s: s["loops"][1].update(mv="m_out"),
        "schema", r"used by more than one loop",
    ),
    "a loop without its ki": (
        lambda s: s.update(parameters=[p for p in s["parameters"] if p["kind"] == "kp"]),
        "schema", r"parameters: missing",
    ),
}


@pytest.mark.parametrize("case", SPEC_CASES)
def test_bad_controller_spec_is_rejected(plant, spec_raw, outcome, case):
    mutate, stage, reason = SPEC_CASES[case]
    mutate(spec_raw)
    rejected(lambda: validate_controller_spec(spec_raw, plant, outcome.pairing), stage, reason)


# ---------------------------------------------------------------------- scenario
def test_valid_scenario_is_accepted(plant, scenario_raw, outcome):
    assert validate_scenario(scenario_raw, plant) == outcome.scenario


def _event_index(scenario: dict, channel: str) -> int:
    return next(i for i, e in enumerate(scenario["events"]) if e["channel"] == channel)


def _drop_channel(scenario: dict, channel: str) -> None:
    scenario["events"] = [e for e in scenario["events"] if e["channel"] != channel]


SCENARIO_CASES = {
    "event outside the channel's range": (
        lambda s: s["events"][_event_index(s, "P")].update(value_n=1.7),
        "semantics", r"events\[0\]\.value_n: 1\.7 is outside the range of P \(\[0, 1\] normalized\)",
    ),
    "event off the control grid": (
        lambda s: s["events"][1].update(time_s=s["events"][1]["time_s"] + 0.1),
        "semantics", r"events\[1\]\.time_s: .* s is not on the 0\.25 s control grid",
    ),
    "a CV without a settling time": (
        lambda s: s["settling_times_s"].pop("T"),
        "semantics", r"settling_times_s: no measured settling time for \['T'\]",
    ),
    "a settling time that is not positive": (
        lambda s: s["settling_times_s"].update(T=0.0),
        "semantics", r"settling_times_s: not positive finite times: \{'T': 0\.0\}",
    ),
    "a disturbance never stepped": (
        lambda s: _drop_channel(s, "T_in"),
        "semantics", r"events: channels \['T_in'\] are never stepped; the scenario must cover them",
    ),
    "a set-point never stepped": (
        lambda s: _drop_channel(s, "T"),
        "semantics", r"channels \['T'\] are never stepped",
    ),
    "event on a channel of the wrong role": (
        lambda s: s["events"][0].update(channel="m_in"),
        "semantics", r"events\[0\]\.channel: 'm_in' is not a setpoint channel of gas_preheater",
    ),
    "event after the end": (
        lambda s: s["events"][-1].update(time_s=s["duration_s"] + 1.0),
        "schema", r"the returned scenario does not match its schema: .*is not before the end",
    ),
    "missing duration": (
        lambda s: s.pop("duration_s"),
        "schema", r"duration_s: Field required",
    ),
}


@pytest.mark.parametrize("case", SCENARIO_CASES)
def test_bad_scenario_is_rejected(plant, scenario_raw, case):
    mutate, stage, reason = SCENARIO_CASES[case]
    mutate(scenario_raw)
    rejected(lambda: validate_scenario(scenario_raw, plant), stage, reason)


def test_a_result_that_is_not_a_mapping_is_a_schema_error(plant, outcome):
    rejected(lambda: validate_pairing([["P", "m_out"]], plant), "schema", r"pairing does not match its schema")
    rejected(lambda: validate_controller_spec("PI", plant, outcome.pairing), "schema", r"controller spec does not")
    rejected(lambda: validate_scenario(None, plant), "schema", r"scenario does not match its schema")


def test_scenario_is_checked_on_the_design_control_grid(plant, scenario_raw):
    scenario = copy.deepcopy(scenario_raw)
    # 2.5 s blocks sit on a 0.25 s grid but not on a 1.0 s one.
    rejected(lambda: validate_scenario(scenario, plant, dt_control_s=1.0), "semantics", r"not on the 1\.0 s control grid")
