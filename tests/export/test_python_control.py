"""result.to_control(): python-control systems whose margins are the evidence's margins."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from autoctl.export.python_control import control_systems_of_run

control = pytest.importorskip("control")


@pytest.fixture(scope="module")
def systems(gas_run):
    return gas_run.to_control()


def test_margins_from_the_exported_loops_are_the_evidences(gas_run, systems):
    evidence = json.loads((gas_run.out_dir / "evidence.json").read_text())["robustness"]["optimized"]
    again = systems.robustness().to_dict()
    for key in ("eigenvalues", "loops", "disk_margin", "mimo_sensitivity_peak", "stable"):
        assert again[key] == evidence[key], key
    # The run folder gives the same systems as the result.
    from_folder = control_systems_of_run(gas_run.out_dir)
    np.testing.assert_array_equal(from_folder.closed_loop_sampled.A, systems.closed_loop_sampled.A)


def test_a_users_own_loop_breaking_finds_the_evidences_crossovers(gas_run, systems):
    """Loop i broken at its MV, the others closed, built by hand from the exported named systems."""
    evidence = json.loads((gas_run.out_dir / "evidence.json").read_text())["robustness"]["optimized"]
    dt = systems.sample_time_s
    P = systems.plant_sampled
    cvs, mvs = P.output_labels, P.input_labels
    for recorded, (name, ctrl) in zip(evidence["loops"], systems.controllers_sampled.items()):
        assert recorded["name"] == name
        mv, cv = ctrl.output_labels[0], ctrl.input_labels[0][2:]
        others = [c for n, c in systems.controllers_sampled.items() if n != name]
        # e = -y for the other loops (set-points at zero); their MVs feed the plant.
        negations = [control.summing_junction(inputs=[f"-{c.input_labels[0][2:]}"], output=c.input_labels[0],
                                              dt=dt, name=f"neg_{c.name}") for c in others]
        open_at_mv = control.interconnect([P, *others, *negations], inplist=[mv], outlist=[cv], check_unused=False)
        L = ctrl * open_at_mv

        def at(w):
            return complex(np.asarray(L(np.exp(1j * w * dt))).reshape(-1)[0])

        wgc, wpc = recorded["gain_crossover_rad"], recorded["phase_crossover_rad"]
        assert abs(at(wgc)) == pytest.approx(1.0, rel=1e-8)
        assert 180.0 + math.degrees(np.angle(at(wgc))) == pytest.approx(recorded["phase_margin_deg"], abs=1e-6)
        value = at(wpc)
        assert value.real < 0 and abs(value.imag) <= 1e-8 * abs(value)
        assert max(1 / abs(value), abs(value)) == pytest.approx(recorded["gain_margin"], rel=1e-8)
        # Ms = 1 / min |1 + L| on a fine grid up to the Nyquist frequency.
        grid = np.logspace(-5, math.log10(math.pi / dt), 20000)
        z = np.exp(1j * grid * dt)
        A, B, C, D = (np.asarray(m) for m in (L.A, L.B, L.C, L.D))
        resolvent = np.linalg.solve(z[:, None, None] * np.eye(A.shape[0]) - A, np.broadcast_to(B, (z.size, *B.shape)))
        response = (C @ resolvent + D).reshape(-1)
        ms = 1.0 / np.min(np.abs(1.0 + response))
        assert ms == pytest.approx(recorded["sensitivity_peak"], rel=1e-4)
    assert set(cvs) == {c.name for c in gas_run.plant.cvs} and set(mvs) == {m.name for m in gas_run.plant.mvs}


def test_closed_loops_have_the_evidences_eigenvalues_and_track_set_points(gas_run, systems):
    evidence = json.loads((gas_run.out_dir / "evidence.json").read_text())["robustness"]["optimized"]
    recorded = np.sort_complex([complex(re, im) for re, im in evidence["eigenvalues"]])
    got = np.sort_complex(np.linalg.eigvals(systems.closed_loop_sampled.A))
    np.testing.assert_allclose(got, recorded, atol=1e-12)
    n_cv = len(gas_run.plant.cvs)
    for closed in (systems.closed_loop, systems.closed_loop_sampled):
        assert closed.input_labels == [f"{c.name}_sp" for c in gas_run.plant.cvs]
        assert closed.output_labels == [c.name for c in gas_run.plant.cvs] + [m.name for m in gas_run.plant.mvs]
        # Integral action in every loop: unit steady-state gain from each set-point to its CV.
        np.testing.assert_allclose(control.dcgain(closed)[:n_cv, :n_cv], np.eye(n_cv), atol=1e-9)
    for name, continuous in systems.controllers.items():
        sampled = systems.controllers_sampled[name]
        assert continuous.isctime() and sampled.dt == systems.sample_time_s


def test_a_decoupled_design_exports_d_times_the_loops(tmp_path):
    from autoctl.export.python_control import control_systems
    from cases import decoupled_case

    case = decoupled_case(tmp_path)
    spec, plant = case.law.spec, case.plant
    systems = control_systems(plant, spec, case.law.theta, case.settings.dt_control_s)
    M = systems.decoupler
    np.testing.assert_array_equal(M, spec.input_mixing([m.name for m in plant.mvs]))
    # The controller the plant sees is D times the loops' own controllers, at every frequency.
    K, loops = systems.controller_sampled, list(systems.controllers_sampled.values())
    z = np.exp(0.3j * case.settings.dt_control_s)
    K_loops = np.diag([complex(np.asarray(k(z)).ravel()[0]) for k in loops])
    np.testing.assert_allclose(np.asarray(K(z)), M @ K_loops, rtol=1e-12)
    # Its closed loop has the robustness analysis's eigenvalues (the plant in loop with D K).
    eig = np.sort_complex(np.linalg.eigvals(systems.closed_loop_sampled.A))
    np.testing.assert_allclose(eig, np.sort_complex(np.asarray(systems.robustness().eigenvalues)), atol=1e-10)


def test_a_mid_ranging_design_is_refused_naming_what_is_missing():
    from autoctl.errors import UserInputError
    from autoctl.export.python_control import control_systems
    from cases import mid_ranging_case

    case = mid_ranging_case()
    with pytest.raises(UserInputError, match="python-control export do not analyse a valve-position") as info:
        control_systems(case.plant, case.law.spec, case.law.theta, case.settings.dt_control_s)
    assert info.value.field == "controller_spec.valve_position"
