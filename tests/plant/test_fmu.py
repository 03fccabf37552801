"""FMI 2.0 model-exchange FMUs as plants: the gas preheater built as an FMU from C by this test."""

from __future__ import annotations

import hashlib
import zipfile
from pathlib import Path

import numpy as np
import pytest

import autoctl
from autoctl.analysis.linear import linearize
from autoctl.controller import ControllerSpec
from autoctl.errors import PlantContractError
from autoctl.generation.pipeline import _prompt_context
from autoctl.generation.sandbox import SandboxLimits, run_unrestricted_in_sandbox
from autoctl.plant.description import describe_plant
from autoctl.simulation import ClosedLoopEngine, Scenario, ScenarioEvent
from autoctl.simulation.engine import EngineSettings
from autoctl.strategies.context import StrategyContext
from fmu_build import GAS_SIDE_FILE, HERE, build_fmu
from support.plants import GAS_PREHEATER, SHORT_DESIGN

pytest.importorskip("fmpy")


@pytest.fixture(scope="module")
def gas_fmu(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fmu")
    fmu = build_fmu(folder)
    (folder / "gas_preheater.fmu.toml").write_text(GAS_SIDE_FILE)
    return fmu


@pytest.fixture(scope="module")
def gas_fmu_exact(tmp_path_factory):
    """The same FMU declaring providesDirectionalDerivative: CasADi uses its exact forward mode."""
    folder = tmp_path_factory.mktemp("fmu_exact")
    fmu = build_fmu(folder, directional_derivatives=True)
    (folder / "gas_preheater.fmu.toml").write_text(GAS_SIDE_FILE)
    return fmu


@pytest.fixture(scope="module")
def plants(gas_fmu):
    return autoctl.load_plant(gas_fmu), autoctl.load_plant(GAS_PREHEATER)


def test_channels_come_from_the_fmu_and_the_side_file(plants, gas_fmu):
    fmu, python = plants
    assert fmu.source_path == str(gas_fmu) and len(fmu.source_sha256) == 64
    assert [s.name for s in fmu.states] == ["m", "T_gas"] and [s.unit for s in fmu.states] == ["kg", "K"]
    for ours, theirs in zip(fmu.channels, python.channels):
        assert (ours.name, ours.role, ours.unit, ours.lower, ours.upper) == \
            (theirs.name, theirs.role, theirs.unit, theirs.lower, theirs.upper)
        assert ours.nominal == pytest.approx(theirs.nominal, rel=1e-15)
        assert ours.normalization.kind == theirs.normalization.kind
    assert fmu.channel("Q").description == "heat input"  # from the FMU, the side file left it out


def test_the_plants_hash_covers_the_fmu_and_its_side_file(plants, gas_fmu, tmp_path):
    copy = tmp_path / "gas_preheater.fmu"
    copy.write_bytes(gas_fmu.read_bytes())
    (tmp_path / "gas_preheater.fmu.toml").write_text(GAS_SIDE_FILE.replace("span = 50.0", "span = 40.0"))
    fmu, other = plants[0], autoctl.load_plant(copy)
    assert other.fmu_facts["fmu_sha256"] == fmu.fmu_facts["fmu_sha256"]
    assert other.source_sha256 != fmu.source_sha256  # another plant: no resume or cache takes it for the first


def test_closed_loop_through_the_fmu_equals_the_python_model(plants):
    """Same law, same RK4 on the engine's path; the states differ only by the Python model's scaling."""
    fmu, python = plants
    evidence_spec = {"loops": [{"cv": "P", "mv": "m_out", "sign": -1}, {"cv": "T", "mv": "Q", "sign": 1}],
                     "parameters": [{"name": n, "loop": i // 2, "kind": k, "initial": v, "lower": 0.0, "upper": 10.0}
                                    for i, (n, k, v) in enumerate([("Kp_P", "kp", 0.1), ("Ki_P", "ki", 0.01),
                                                                   ("Kp_T", "kp", 0.35), ("Ki_T", "ki", 0.1)])],
                     "feedforward": [{"mv": "m_out", "expression": "m_out_nom + 0.667 * (m_in - m_in_nom)"}],
                     "anti_windup": {"kind": "clamping"}}
    spec = ControllerSpec.model_validate(evidence_spec)
    scenario = Scenario(duration_s=100.0, events=[
        ScenarioEvent(time_s=10.0, signal="setpoint", channel="P", value_n=0.6),
        ScenarioEvent(time_s=50.0, signal="disturbance", channel="m_in", value_n=0.7)])
    settings = EngineSettings(dt_control_s=0.25, rk4_substeps=2, jit=False)
    a = ClosedLoopEngine(fmu, spec, scenario, settings).simulate(spec.theta_initial)
    b = ClosedLoopEngine(python, spec, scenario, settings).simulate(spec.theta_initial)
    assert not a.failed and not b.failed
    for field in ("y", "u"):
        ref = getattr(b, field)
        assert np.max(np.abs(getattr(a, field) - ref) / np.max(np.abs(ref), axis=0)) < 1e-12, field
    np.testing.assert_allclose(a.x_physical, b.x_physical, rtol=1e-12)


def test_linearization_through_the_fmu_matches_to_its_derivatives_accuracy(plants, gas_fmu_exact):
    """Finite differences (no directional derivatives) to ~1e-7; the FMU's own forward mode to rounding."""
    fmu, python = plants
    scales = np.array([s.scale for s in python.states])
    lp = linearize(python)
    for plant, rtol in ((fmu, 1e-5), (autoctl.load_plant(gas_fmu_exact), 1e-13)):
        lf = linearize(plant)
        # Python states are scaled (x_s = x / scale): A is similar under the scaling, B and C rescale.
        np.testing.assert_allclose(lf.A, lp.A, rtol=rtol, atol=1e-8 * rtol)
        np.testing.assert_allclose(lf.B, lp.B * scales[:, None], rtol=rtol, atol=1e-6 * rtol)
        np.testing.assert_allclose(lf.C * scales[None, :], lp.C, rtol=rtol, atol=1e-6 * rtol)


def test_the_sandbox_child_loads_the_fmu_from_a_read_only_folder(plants, gas_fmu):
    """The child sees the unzipped FMU read-only (nothing else of the parent's files) and probes the FMU
    itself: its step response equals the parent's bit for bit."""
    fmu, _ = plants
    folder = fmu.fmu_functions.folder
    assert (Path(folder) / "binaries").is_dir() and fmu.fmu_functions.folder not in fmu.fmu_summary
    probe = f"""
import os
def attack(ctx):
    seen = {{"listing": sorted(os.listdir({folder!r})), "fmu_visible": os.path.exists({str(gas_fmu)!r})}}
    try:
        os.mkdir(os.path.join({folder!r}, "planted"))
        seen["write"] = "allowed"
    except OSError as exc:
        seen["write"] = exc.strerror
    seen["step"] = ctx.held_step_response("Q", 0.1, 5.0)
    return seen
"""
    spec = {"plant_path": str(gas_fmu), "dt_control_s": 0.25, "plant_description": describe_plant(fmu)}
    seen = run_unrestricted_in_sandbox(probe, entry="attack", limits=SandboxLimits(timeout_s=120.0),
                                       context_spec=spec).result
    assert "binaries" in seen["listing"] and "modelDescription.xml" in seen["listing"]
    assert seen["fmu_visible"] is False and seen["write"] != "allowed"
    assert seen["step"] == StrategyContext(fmu).held_step_response("Q", 0.1, 5.0)


def test_a_design_from_the_fmu_reaches_the_python_models_pairing_and_j(gas_fmu_exact, gas_run, tmp_path):
    """Same options as the Python design (``gas_run``): the same pairing, the same J to rounding.

    The integration is the engine's RK4 on both (trajectories equal to 1e-14 for one controller,
    above), and this FMU's directional derivatives make its linearization exact, so the initial
    gains, the box and every evaluation agree to rounding. (Without them CasADi's finite differences
    move the linearization, and so J, by ~1e-7 relative: docs/fmu-plants.md.)
    """
    gas_fmu = gas_fmu_exact
    run = autoctl.design(gas_fmu, out_dir=tmp_path / "run", cache_dir=tmp_path / "cache", **SHORT_DESIGN)
    ours, theirs = run.evidence, gas_run.evidence
    assert ours.pairing["pairs"] == theirs.pairing["pairs"] == [{"cv": "P", "mv": "m_out"}, {"cv": "T", "mv": "Q"}]
    assert ours.tuning.best_objective == pytest.approx(theirs.tuning.best_objective, rel=1e-9)
    np.testing.assert_allclose([e.objective for e in ours.tuning.evaluations],
                               [e.objective for e in theirs.tuning.evaluations], rtol=1e-9)
    assert len(ours.tuning.evaluations) == len(theirs.tuning.evaluations)
    facts = ours.plant["fmu"]
    assert facts["fmu_sha256"] == hashlib.sha256(gas_fmu.read_bytes()).hexdigest()
    assert facts["side_file_sha256"] == hashlib.sha256(GAS_SIDE_FILE.encode()).hexdigest()
    assert facts["guid"] == "{8c4e810f-3df3-4a00-8276-176fa3c9f000}" and facts["fmi_version"] == "2.0"
    assert ours.plant["source_sha256"] not in (facts["fmu_sha256"], theirs.plant["source_sha256"])
    assert all(a["ok"] for a in ours.generation_attempts)  # every piece ran in the sandbox on the FMU
    # The worker started before the plant reached it already had the FMU's folder bound: the first job
    # ran on it, not on a replacement.
    assert ours.generation_attempts[0]["sandbox_worker"] == 1


def test_the_prompt_shows_the_fmus_description_and_side_file_not_its_binary(plants):
    fmu, _ = plants
    context = _prompt_context(fmu, {}, {}, {}, {})
    text = context["model_source"]
    assert context["model_filename"] == "gas_preheater.fmu" and text == fmu.fmu_summary
    assert "m_out: input, continuous, kg/s, 100.0, outlet mass flow" in text
    assert 'name = "m_out"' in text and "\x00" not in text  # the side file, no binary


def test_a_binary_that_crashes_when_loaded_is_a_named_error_not_the_callers_death(tmp_path):
    fmu = build_fmu(tmp_path, name="crashing", defines=("AUTOCTL_TEST_CRASH_AT_INSTANTIATE",))
    (tmp_path / "crashing.fmu.toml").write_text(GAS_SIDE_FILE)
    with pytest.raises(PlantContractError, match=r"binary of crashing.fmu killed the Python process \(SIGSEGV\)") as info:
        autoctl.load_plant(fmu)
    assert info.value.field == "source" and "export the FMU again" in info.value.fix


FMI3_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="tank3" instantiationToken="{8c4e810f-3df3-4a00-8276-176fa3c9f001}">
  <ModelExchange modelIdentifier="tank3"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="h" valueReference="1" causality="local" variability="continuous" initial="exact" start="1"/>
    <Float64 name="der(h)" valueReference="2" causality="local" variability="continuous" derivative="1"/>
  </ModelVariables>
  <ModelStructure><ContinuousStateDerivative valueReference="2"/><InitialUnknown valueReference="2"/></ModelStructure>
</fmiModelDescription>
"""


def _variant(tmp_path, description: str, side: str = GAS_SIDE_FILE, name: str = "variant"):
    fmu = build_fmu(tmp_path, description=description, name=name)
    (tmp_path / f"{name}.fmu.toml").write_text(side)
    return fmu


def test_refusals_name_the_field_and_the_fix(tmp_path, gas_fmu):
    corrupt = tmp_path / "corrupt.fmu"
    corrupt.write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(PlantContractError, match="not a readable FMU") as info:
        autoctl.load_plant(corrupt)
    assert info.value.field == "source"

    fmi3 = tmp_path / "tank3.fmu"  # a valid FMI 3.0 description (FMPy validates it): refused by name
    with zipfile.ZipFile(fmi3, "w") as archive:
        archive.writestr("modelDescription.xml", FMI3_DESCRIPTION)
    (tmp_path / "tank3.fmu.toml").write_text('[[mvs]]\nname = "u"\n[[cvs]]\nname = "h"\n')
    with pytest.raises(PlantContractError, match="is an FMI 3.0 FMU; this version reads FMI 2.0") as info:
        autoctl.load_plant(fmi3)
    assert info.value.field == "source" and "FMI 2.0 model-exchange" in info.value.fix

    description = (HERE / "modelDescription.xml").read_text()
    cosim = description.replace('<ModelExchange modelIdentifier="gas_preheater" canNotUseMemoryManagementFunctions="true"/>',
                                '<CoSimulation modelIdentifier="gas_preheater" canHandleVariableCommunicationStepSize="true"/>')
    with pytest.raises(PlantContractError, match="co-simulation-only FMU") as info:
        autoctl.load_plant(_variant(tmp_path / "cs", cosim))
    assert "model-exchange" in info.value.fix

    static = description.replace('<Derivatives><Unknown index="2"/><Unknown index="4"/></Derivatives>', "")
    for state in ("m", "T_gas"):
        static = static.replace(f'name="der({state})"', f'name="d_{state}"')
    static = static.replace('<Real derivative="1"/>', "<Real/>").replace('<Real derivative="3"/>', "<Real/>")
    static = static.replace('<Unknown index="2"/><Unknown index="4"/><Unknown index="9"/>', '<Unknown index="9"/>')
    with pytest.raises(PlantContractError, match="no continuous states"):
        autoctl.load_plant(_variant(tmp_path / "static", static))

    missing = GAS_SIDE_FILE.replace('name = "m_out"', 'name = "m_out"\nvariable = "m_outlet"')
    with pytest.raises(PlantContractError, match="'m_outlet' is not a variable of the FMU") as info:
        autoctl.load_plant(_variant(tmp_path / "missing", description, missing))
    assert info.value.field == "side_file.mvs[0].variable"
    assert info.value.fix == "name one of the FMU's inputs: Q, T_in, m_in, m_out."

    wrong_role = GAS_SIDE_FILE.replace('[[cvs]]\nname = "P"', '[[cvs]]\nname = "P"\nvariable = "m_in"')
    with pytest.raises(PlantContractError, match="'m_in' is an input, not an output"):
        autoctl.load_plant(_variant(tmp_path / "role", description, wrong_role))

    lonely = tmp_path / "lonely"
    lonely.mkdir()
    fmu = lonely / "gas.fmu"
    fmu.write_bytes(gas_fmu.read_bytes())
    with pytest.raises(PlantContractError, match="no side file") as info:
        autoctl.load_plant(fmu)
    assert info.value.field == "side_file"


def test_a_monitored_cv_of_an_fmu_plant_stays_a_secondary_measurement(plants):
    """The controlled part keeps a monitored CV as a measurement through the FMU too, as the engine reads it."""
    import dataclasses

    fmu, python = (dataclasses.replace(p, control={"monitored_cvs": ["T"]}).controlled_part() for p in plants)
    assert [m.name for m in fmu.measurements] == ["T"] and fmu.measurement_function is not None
    args = (0.0, fmu.x_nominal, fmu.u_nominal, fmu.d_nominal_source)
    assert float(fmu.measurement_function(*args)) == pytest.approx(float(python.measurement_function(
        0.0, python.x_nominal, python.u_nominal, python.d_nominal_source)), rel=1e-12)
    spec = ControllerSpec.model_validate({
        "loops": [{"cv": "P", "mv": "m_out", "sign": -1}],
        "parameters": [{"name": "Kp_P", "loop": 0, "kind": "kp", "initial": 0.1, "lower": 0.0, "upper": 10.0},
                       {"name": "Ki_P", "loop": 0, "kind": "ki", "initial": 0.01, "lower": 0.0, "upper": 10.0}]})
    scenario = Scenario(duration_s=20.0, events=[ScenarioEvent(time_s=2.0, signal="setpoint", channel="P", value_n=0.6)])
    settings = EngineSettings(dt_control_s=0.25, rk4_substeps=2, jit=False)
    a, b = (ClosedLoopEngine(p, spec, scenario, settings).simulate(spec.theta_initial) for p in (fmu, python))
    assert not a.failed and np.max(np.abs(a.y - b.y) / np.max(np.abs(b.y), axis=0)) < 1e-12
