"""The Structured Text export: parsed by blark, executed by a blark-tree interpreter, equal to the C step."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from autoctl.cli import main
from autoctl.export.c_code import write_c
from autoctl.export.structured_text import st_real, write_st
from cases import decoupled_case, pid_case, saturating_case
from compiled import CompiledController, compile_export
from loop_harness import max_relative_difference, run_closed_loop
from st_interpreter import FunctionBlockInstance

pytest.importorskip("blark")
TC6 = "{http://www.plcopen.org/xml/tc6_0201}"


class STController:
    """``step(y, r, d) -> u`` through the interpreted function block (signal names from the law)."""

    def __init__(self, fb: FunctionBlockInstance, law) -> None:
        self.fb, self.law = fb, law

    def step(self, y, r, d):
        inputs = {p.name: float(v) for p, v in zip(self.law.measurements, y)}
        inputs |= {p.name: float(v) for p, v in zip(self.law.setpoints, r)}
        inputs |= {p.name: float(v) for p, v in zip(self.law.disturbances, d)}
        out = self.fb.call(**inputs, Reset=False)
        assert out["ERROR"] is False
        return np.array([out[p.name.upper()] for p in self.law.mvs])


def test_cli_st_export_of_the_gas_run_parses_and_its_xml_holds_the_same_block(gas_run, tmp_path):
    out = tmp_path / "st"
    assert main(["export", str(gas_run.out_dir), "--to", "st", "--out", str(out), "--name", "gas_ctrl"]) == 0
    source = (out / "FB_gas_ctrl.st").read_text()
    fb = FunctionBlockInstance(source)  # raises unless blark parses it
    assert fb.name == "FB_gas_ctrl"
    assert fb.inputs == ["P", "T", "P_SP", "T_SP", "M_IN", "T_IN", "RESET"]
    assert fb.outputs == ["M_OUT", "Q", "M_OUT_CMD", "Q_CMD", "ERROR"]
    assert "AC_DT : LREAL := 0.25;" in source and "Sampling contract" in source
    root = ET.parse(out / "FB_gas_ctrl.xml").getroot()
    assert root.tag == f"{TC6}project"
    pou = root.find(f"{TC6}types/{TC6}pous/{TC6}pou")
    assert pou.get("name") == "FB_gas_ctrl" and pou.get("pouType") == "functionBlock"
    inputs = [v.get("name") for v in pou.find(f"{TC6}interface/{TC6}inputVars")]
    assert [n.upper() for n in inputs] == fb.inputs
    body = pou.find(f"{TC6}body/{TC6}ST")[0].text
    assert body in source, "the XML's ST body is the .st file's body (the one blark parsed above)"


def test_pid_block_in_closed_loop_equals_the_engine_and_the_c_step(tmp_path):
    case = pid_case(tmp_path)
    export = write_st(case.law, tmp_path / "st", name="pid_ctrl")
    st = STController(FunctionBlockInstance(export.structured_text.read_text()), case.law)
    ref = case.reference
    kwargs = dict(dt_control_s=case.settings.dt_control_s, rk4_substeps=case.settings.rk4_substeps)
    y, u = run_closed_loop(st.step, case.plant, ref.t, ref.r, ref.d, **kwargs)
    assert max_relative_difference(y, ref.y) < 1e-12 and max_relative_difference(u, ref.u) < 1e-12
    compiled = CompiledController(compile_export(write_c(case.law, tmp_path / "c", name="pid_ctrl"), tmp_path / "b"),
                                  "pid_ctrl", n_u=1)
    y_c, u_c = run_closed_loop(compiled.step, case.plant, ref.t, ref.r, ref.d, **kwargs)
    np.testing.assert_array_equal(u, u_c)  # same instructions, same order: the same doubles
    np.testing.assert_array_equal(y, y_c)


def test_saturating_feedforward_block_equals_the_c_step_bit_for_bit(gas_run, tmp_path):
    # The run's own law (clamping), held against the heater's limit: the same block as the CLI's export.
    case = saturating_case(gas_run, gas_run.controller_spec.anti_windup.model_dump())
    st_source = write_st(case.law, tmp_path / "st", name="gas_ctrl").structured_text.read_text()
    st = STController(FunctionBlockInstance(st_source), case.law)
    compiled = CompiledController(compile_export(write_c(case.law, tmp_path / "c", name="gas_ctrl"), tmp_path / "b"),
                                  "gas_ctrl", n_u=2)
    ref = case.reference
    y, u = run_closed_loop(st.step, case.plant, ref.t, ref.r, ref.d, dt_control_s=case.settings.dt_control_s,
                           rk4_substeps=case.settings.rk4_substeps)
    assert max_relative_difference(u, ref.u) < 1e-12 and max_relative_difference(y, ref.y) < 1e-12
    # Open loop on the same inputs from a cold start: every MV equal to the compiled C step's.
    st.fb.power_up()
    compiled.reset()
    for k in range(len(ref.t)):
        np.testing.assert_array_equal(compiled.step(ref.y[k], ref.r[k], ref.d[k]), st.step(ref.y[k], ref.r[k], ref.d[k]))


def test_decoupled_block_in_closed_loop_equals_the_engine(tmp_path):
    case = decoupled_case(tmp_path, "clamping")
    st = STController(FunctionBlockInstance(write_st(case.law, tmp_path / "st", name="dec").structured_text.read_text()),
                      case.law)
    ref = case.reference
    y, u = run_closed_loop(st.step, case.plant, ref.t, ref.r, ref.d, dt_control_s=case.settings.dt_control_s,
                           rk4_substeps=case.settings.rk4_substeps)
    assert max_relative_difference(y, ref.y) < 1e-12
    assert max_relative_difference(u, ref.u) < 1e-12


def test_reset_and_a_non_finite_input(tmp_path):
    case = pid_case(tmp_path)
    fb = FunctionBlockInstance(write_st(case.law, tmp_path / "st", name="pid_ctrl").structured_text.read_text())
    first = fb.call(y0=1.0, y0_sp=1.2, Reset=False)
    second = fb.call(y0=1.0, y0_sp=1.2, Reset=False)
    assert second["U0"] != first["U0"], "the integrator moved"
    held = fb.call(y0=math.nan, y0_sp=1.2, Reset=False)
    assert held["ERROR"] is True and held["U0"] == second["U0"]
    assert fb.call(y0=1.0, y0_sp=1.2, Reset=True)["U0"] == first["U0"], "Reset restarts the law"


@pytest.mark.parametrize("value, text", [(0.25, "0.25"), (1e-12, "1.0E-12"), (-2e8, "-200000000.0"),
                                         (1 / 3, "0.3333333333333333")])
def test_lreal_literals_read_back_exactly(value, text):
    assert st_real(value) == text and float(text) == value


def test_mid_ranging_block_in_closed_loop_equals_the_engine(tmp_path):
    from cases import mid_ranging_case

    case = mid_ranging_case("clamping")
    st = STController(FunctionBlockInstance(write_st(case.law, tmp_path / "st", name="vpc").structured_text.read_text()),
                      case.law)
    ref = case.reference
    y, u = run_closed_loop(st.step, case.plant, ref.t, ref.r, ref.d, dt_control_s=case.settings.dt_control_s,
                           rk4_substeps=case.settings.rk4_substeps)
    assert max_relative_difference(y, ref.y) < 1e-12
    assert max_relative_difference(u, ref.u) < 1e-12


def test_a_cascade_block_reads_its_secondary_measurement_and_equals_the_engine(tmp_path):
    from cases import cascade_case

    case = cascade_case("clamping")
    text = write_st(case.law, tmp_path / "st", name="cascade").structured_text.read_text()
    assert "T_jacket" in text
    st = STController(FunctionBlockInstance(text), case.law)
    ref = case.reference
    y, u = run_closed_loop(st.step, case.plant, ref.t, ref.r, ref.d, dt_control_s=case.settings.dt_control_s,
                           rk4_substeps=case.settings.rk4_substeps, secondary=True)
    assert max_relative_difference(y, ref.y) < 1e-12
    assert max_relative_difference(u, ref.u) < 1e-12
