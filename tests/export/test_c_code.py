"""The C export compiled with gcc and run in closed loop: the engine's trajectories to 1e-12."""

from __future__ import annotations

import ctypes
import json
import math

import numpy as np
import pytest

from autoctl.cli import main
from autoctl.evidence.record import load_trajectories
from autoctl.export.c_code import write_c
from cases import decoupled_case, pid_case, saturating_case
from compiled import CompiledController, compile_export, undefined_symbols
from loop_harness import max_relative_difference, run_closed_loop

#: What the compiled controller may take from outside itself: the C math library, nothing else.
ALLOWED_EXTERNALS = {"fmin", "fmax", "exp", "log", "sqrt", "pow", "fabs", "sin", "cos", "tan", "tanh", "atan",
                     "atan2", "floor", "ceil", "_ITM_deregisterTMCloneTable", "_ITM_registerTMCloneTable",
                     "__cxa_finalize", "__gmon_start__"}
N_REPLAY_STEPS = 1200


def _closed_loop(compiled, case):
    ref = case.reference
    return run_closed_loop(compiled.step, case.plant, ref.t, ref.r, ref.d, dt_control_s=case.settings.dt_control_s,
                           rk4_substeps=case.settings.rk4_substeps)


def test_cli_export_of_the_gas_run_compiles_and_reproduces_the_replay(gas_run, tmp_path, capsys):
    out = tmp_path / "c"
    assert main(["export", str(gas_run.out_dir), "--to", "c", "--out", str(out), "--name", "gas_ctrl"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["gas_ctrl.c", "gas_ctrl.h", "gas_ctrl_law.c", "gas_ctrl_law.h"]
    assert str(out / "gas_ctrl.h") in capsys.readouterr().out
    header = (out / "gas_ctrl.h").read_text()
    assert "#define GAS_CTRL_DT 0.25" in header and "[0] P (Pa), [1] T (K)" in header
    from autoctl.export.c_code import CExport

    export = CExport("gas_ctrl", out / "gas_ctrl.h", out / "gas_ctrl.c", out / "gas_ctrl_law.h", out / "gas_ctrl_law.c")
    library = compile_export(export, tmp_path / "build")
    assert undefined_symbols(library) <= ALLOWED_EXTERNALS, "no malloc, no I/O: only the math library"
    compiled = CompiledController(library, "gas_ctrl", n_u=2)
    replay = load_trajectories(gas_run.out_dir / "trajectories.npz")["optimized"]
    engine = json.loads((gas_run.out_dir / "evidence.json").read_text())["configuration"]["engine"]
    n = N_REPLAY_STEPS
    y, u = run_closed_loop(compiled.step, gas_run.plant, replay["t"][:n], replay["r"][:n], replay["d"][:n],
                           dt_control_s=engine["dt_control_s"], rk4_substeps=engine["rk4_substeps"])
    assert max_relative_difference(y, replay["y"][:n]) < 1e-12
    assert max_relative_difference(u, replay["u"][:n]) < 1e-12


def test_pid_export_reproduces_the_engine(tmp_path):
    case = pid_case(tmp_path)
    export = write_c(case.law, tmp_path / "c", name="pid_ctrl")
    compiled = CompiledController(compile_export(export, tmp_path / "build"), "pid_ctrl", n_u=1)
    y, u = _closed_loop(compiled, case)
    assert np.ptp(case.reference.y[:, 0]) > 0.04
    assert max_relative_difference(y, case.reference.y) < 1e-12
    assert max_relative_difference(u, case.reference.u) < 1e-12


@pytest.mark.parametrize("anti_windup", [{"kind": "clamping"}, {"kind": "back_calculation", "tracking_time_s": 20.0}],
                         ids=["clamping", "back_calculation"])
def test_feedforward_and_active_anti_windup_reproduce_the_engine(gas_run, tmp_path, anti_windup):
    case = saturating_case(gas_run, anti_windup)
    export = write_c(case.law, tmp_path / "c", name="gas_sat")
    compiled = CompiledController(compile_export(export, tmp_path / "build"), "gas_sat", n_u=2)
    y, u = _closed_loop(compiled, case)
    assert max_relative_difference(y, case.reference.y) < 1e-12
    assert max_relative_difference(u, case.reference.u) < 1e-12
    # The unsaturated command comes out too (here: of the last step).
    u_cmd_last = [m.normalization.denormalize(v) for m, v in zip(case.plant.mvs, case.reference.u_cmd_n[-1])]
    np.testing.assert_allclose(compiled.u_cmd, u_cmd_last, rtol=1e-12)


@pytest.mark.parametrize("anti_windup", ["clamping", "back_calculation"])
def test_a_static_decoupler_and_its_anti_windup_reproduce_the_engine(tmp_path, anti_windup):
    case = decoupled_case(tmp_path, anti_windup)
    compiled = CompiledController(compile_export(write_c(case.law, tmp_path / "c", name="dec"), tmp_path / "b"),
                                  "dec", n_u=2)
    y, u = _closed_loop(compiled, case)
    assert max_relative_difference(y, case.reference.y) < 1e-12
    assert max_relative_difference(u, case.reference.u) < 1e-12


def test_a_non_finite_input_is_refused_and_changes_nothing(tmp_path):
    case = pid_case(tmp_path)
    export = write_c(case.law, tmp_path / "c", name="pid_ctrl")
    compiled = CompiledController(compile_export(export, tmp_path / "build"), "pid_ctrl", n_u=1)
    before = bytes(compiled.state)
    ptr = ctypes.POINTER(ctypes.c_double)
    y, r, u = np.array([math.nan]), np.array([1.0]), np.zeros(1)
    code = compiled._step(compiled.state, y.ctypes.data_as(ptr), r.ctypes.data_as(ptr), None, u.ctypes.data_as(ptr),
                          None)
    assert code == 2 and bytes(compiled.state) == before


@pytest.mark.parametrize("anti_windup", ["clamping", "back_calculation"])
def test_mid_ranging_and_its_anti_windup_reproduce_the_engine(tmp_path, anti_windup):
    from cases import mid_ranging_case

    case = mid_ranging_case(anti_windup)
    compiled = CompiledController(compile_export(write_c(case.law, tmp_path / "c", name="vpc"), tmp_path / "b"),
                                  "vpc", n_u=2)
    y, u = _closed_loop(compiled, case)
    assert max_relative_difference(y, case.reference.y) < 1e-12
    assert max_relative_difference(u, case.reference.u) < 1e-12


def test_a_cascade_reproduces_the_engine_in_c(tmp_path):
    from cases import cascade_case

    case = cascade_case("clamping")
    compiled = CompiledController(compile_export(write_c(case.law, tmp_path / "c", name="cascade"), tmp_path / "b"),
                                  "cascade", n_u=1)
    ref = case.reference
    y, u = run_closed_loop(compiled.step, case.plant, ref.t, ref.r, ref.d, dt_control_s=case.settings.dt_control_s,
                           rk4_substeps=case.settings.rk4_substeps, secondary=True)
    assert max_relative_difference(y, ref.y) < 1e-12
    assert max_relative_difference(u, ref.u) < 1e-12
