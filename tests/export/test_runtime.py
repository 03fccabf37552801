"""The runtime controller: the engine's tuned law, stepped from Python in physical units."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import autoctl
from autoctl.controller.pi import initial_controller_state
from autoctl.errors import ExportError
from autoctl.evidence.record import load_trajectories
from loop_harness import max_relative_difference, run_closed_loop

#: Steps of the replay run in closed loop here: the set-point steps of P at 0 s and 274.5 s and their settling.
#: (The whole 17 568-step replay would take ~15 s on a loaded machine; the window covers the law's paths.)
N_STEPS = 1200


def test_runtime_controller_in_closed_loop_reproduces_the_engines_replay(gas_run):
    ctrl = autoctl.load_controller(gas_run.out_dir)
    replay = load_trajectories(gas_run.out_dir / "trajectories.npz")["optimized"]
    engine = json.loads((gas_run.out_dir / "evidence.json").read_text())["configuration"]["engine"]
    assert ctrl.dt_control_s == engine["dt_control_s"]
    n = N_STEPS
    ctrl.reset()
    y, u = run_closed_loop(ctrl.step, gas_run.plant, replay["t"][:n], replay["r"][:n], replay["d"][:n],
                           dt_control_s=engine["dt_control_s"], rk4_substeps=engine["rk4_substeps"])
    assert np.ptp(replay["y"][:n, 0]) > 0.1 * np.max(np.abs(replay["y"][:n, 0] - 1e6)), "the window holds a P step"
    assert max_relative_difference(y, replay["y"][:n]) < 1e-12
    assert max_relative_difference(u, replay["u"][:n]) < 1e-12


def test_result_controller_is_the_run_folders_and_takes_signals_by_name(gas_run):
    by_result, by_folder = gas_run.controller, autoctl.load_controller(gas_run.out_dir)
    np.testing.assert_array_equal(by_result.law.theta, by_folder.law.theta)
    plant = gas_run.plant
    y = {c.name: c.nominal * 1.01 for c in plant.cvs}
    r = {c.name: c.nominal for c in plant.cvs}
    d = {c.name: c.nominal for c in plant.disturbances}
    u_named = by_folder.step(y, r, d, as_dict=True)
    u_ordered = by_result.step(list(y.values()), [v for v in r.values()], list(d.values()))
    assert list(u_named) == [m.name for m in plant.mvs]
    np.testing.assert_array_equal(list(u_named.values()), u_ordered)
    # Set-points by "<cv>_sp" are the same signals.
    by_folder.reset()
    again = by_folder.step(y, {f"{k}_sp": v for k, v in r.items()}, d, as_dict=True)
    assert again == u_named
    # The state advanced: a second step with the same error integrates it once more.
    assert not np.array_equal(by_folder.step(y, r, d), again)


def test_start_state_is_the_engines_initial_controller_state(gas_run):
    law = gas_run.controller.law
    spec = gas_run.controller_spec
    y_n = np.array([c.nominal_n for c in gas_run.plant.cvs])
    expected = initial_controller_state(spec) if not spec.pid_loops else initial_controller_state(
        spec, y_n, [c.name for c in gas_run.plant.cvs], y_n)
    got = np.asarray(law.start([c.nominal for c in gas_run.plant.cvs], [c.nominal for c in gas_run.plant.cvs]))
    np.testing.assert_allclose(got.ravel(), expected, atol=1e-15)


@pytest.mark.parametrize("y, r, d, field", [
    ({"P": 1e6}, {"P": 1e6, "T": 500.0}, {"m_in": 100.0, "T_in": 293.0}, "y['T']"),
    ({"P": 1e6, "T": 500.0, "X": 1.0}, {"P": 1e6, "T": 500.0}, {"m_in": 100.0, "T_in": 293.0}, "y['X']"),
    ([1e6, 500.0, 3.0], [1e6, 500.0], [100.0, 293.0], "y"),
    ([1e6, math.nan], [1e6, 500.0], [100.0, 293.0], "y['T']"),
    ([1e6, 500.0], [1e6, math.inf], [100.0, 293.0], "r['T_sp']"),
    ([1e6, 500.0], [1e6, 500.0], None, "d"),
    ([1e6, 500.0], [1e6, 500.0], [100.0, "hot"], "d['T_in']"),
    ("1e6, 500", [1e6, 500.0], [100.0, 293.0], "y"),
])
def test_wrong_signals_are_refused_with_the_field_and_the_fix(gas_run, y, r, d, field):
    ctrl = gas_run.controller
    with pytest.raises(ExportError) as info:
        ctrl.step(y, r, d)
    assert info.value.field == field
    assert info.value.fix
    assert ctrl.state is None, "a refused step leaves the controller untouched"


def test_a_failed_run_or_a_folder_without_a_design_is_refused(tmp_path, gas_run):
    with pytest.raises(ExportError, match="no evidence.json"):
        autoctl.load_controller(tmp_path)
    failed = tmp_path / "failed"
    failed.mkdir()
    evidence = json.loads((gas_run.out_dir / "evidence.json").read_text())
    evidence.update(status="failed", failure={"stage": "optimize", "error_type": "DesignError",
                                              "message": "every evaluation failed"})
    (failed / "evidence.json").write_text(json.dumps(evidence))
    with pytest.raises(ExportError, match="failed at stage 'optimize'.*no tuned controller") as info:
        autoctl.load_controller(failed)
    assert "run the design again" in info.value.fix


def test_a_changed_model_is_refused(tmp_path, gas_run):
    changed = tmp_path / "model.py"
    changed.write_text(gas_run.plant.source_path and open(gas_run.plant.source_path).read() + "\n# edited\n")
    run = tmp_path / "run"
    run.mkdir()
    evidence = json.loads((gas_run.out_dir / "evidence.json").read_text())
    evidence["plant"]["source_path"] = str(changed)
    (run / "evidence.json").write_text(json.dumps(evidence))
    with pytest.raises(ExportError, match="changed since the design"):
        autoctl.load_controller(run)
    # Passed explicitly, the same channels are accepted (the hash is the caller's responsibility).
    assert autoctl.load_controller(run, plant=changed).law.theta.tolist() == list(evidence["tuning"]["best_theta"])


def test_pid_start_state_is_the_engines(tmp_path):
    from cases import pid_case

    case = pid_case(tmp_path)
    y, r = [1.3], [0.9]  # physical; c = 0.3 weighs the set-point into the filter's start
    y_n, r_n = [c.normalization.normalize(v) for c, v in zip(case.plant.cvs, y)], \
        [c.normalization.normalize(v) for c, v in zip(case.plant.cvs, r)]
    expected = initial_controller_state(case.law.spec, y_n, [c.name for c in case.plant.cvs], r_n)
    np.testing.assert_allclose(np.asarray(case.law.start(y, r)).ravel(), expected, rtol=1e-15, atol=1e-15)
    assert expected[-1] != 0.0


def test_a_decoupled_controller_steps_as_the_engine_ran_it(tmp_path):
    from cases import decoupled_case

    case = decoupled_case(tmp_path, "back_calculation")
    from autoctl.export import RuntimeController

    ctrl = RuntimeController(case.law)
    ref = case.reference
    y, u = run_closed_loop(ctrl.step, case.plant, ref.t, ref.r, ref.d, dt_control_s=case.settings.dt_control_s,
                           rk4_substeps=case.settings.rk4_substeps)
    assert max_relative_difference(y, ref.y) < 1e-12
    assert max_relative_difference(u, ref.u) < 1e-12


def test_a_mid_ranging_controller_steps_as_the_engine_ran_it():
    from cases import mid_ranging_case

    from autoctl.export import RuntimeController

    case = mid_ranging_case("back_calculation")
    ctrl = RuntimeController(case.law)
    assert ctrl.law.state_names[-1] == "I_vp_u_steam"
    ref = case.reference
    y, u = run_closed_loop(ctrl.step, case.plant, ref.t, ref.r, ref.d, dt_control_s=case.settings.dt_control_s,
                           rk4_substeps=case.settings.rk4_substeps)
    assert max_relative_difference(y, ref.y) < 1e-12
    assert max_relative_difference(u, ref.u) < 1e-12


def test_a_cascade_controller_reads_its_secondary_measurement_and_steps_as_the_engine_ran_it():
    from cases import cascade_case

    from autoctl.export import RuntimeController

    case = cascade_case("back_calculation")
    ctrl = RuntimeController(case.law)
    assert [p.name for p in case.law.measurements] == ["T_reactor", "T_jacket"]
    ref = case.reference
    y, u = run_closed_loop(ctrl.step, case.plant, ref.t, ref.r, ref.d, dt_control_s=case.settings.dt_control_s,
                           rk4_substeps=case.settings.rk4_substeps, secondary=True)
    assert max_relative_difference(y, ref.y) < 1e-12
    assert max_relative_difference(u, ref.u) < 1e-12
