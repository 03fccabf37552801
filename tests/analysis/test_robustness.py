"""Margins of decentralized PI loops, checked against python-control and textbook answers."""

import math

import control
import numpy as np
import pytest

from autoctl.analysis.linear import LinearModel
from autoctl.analysis.robustness import (
    MarginRequirements, PILoop, analyze_robustness, loop_systems, pi_loops_from_spec,
)
from autoctl.errors import UserInputError


def _linear(A, B, C, D=None) -> LinearModel:
    A, B, C = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, C))
    D = np.zeros((C.shape[0], B.shape[1])) if D is None else np.atleast_2d(np.asarray(D, float))
    return LinearModel(A=A, B=B, Bd=np.zeros((A.shape[0], 0)), C=C, D=D, Dd=np.zeros((C.shape[0], 0)))


# G(s) = K / (s (tau s + 1)): the first-order-plus-integrator plant, as a 2-state model.
def _integrator_lag(gain=1.0, tau=1.0) -> LinearModel:
    return _linear([[0.0, 1.0], [0.0, -1.0 / tau]], [[0.0], [gain / tau]], [[1.0, 0.0]])


def test_p_control_of_integrator_lag_matches_the_textbook_phase_margin():
    # L = Kp / (s (s + 1)): |L(jw)| = 1 at w^4 + w^2 = Kp^2, PM = 90 deg - atan(w).
    kp = 1.0
    w_c = math.sqrt((-1 + math.sqrt(1 + 4 * kp ** 2)) / 2)
    res = analyze_robustness(_integrator_lag(), [PILoop(0, 0, 1, kp=kp, ki=0.0)])
    loop = res.loops[0]
    assert res.stable
    assert loop.phase_margin_deg == pytest.approx(90 - math.degrees(math.atan(w_c)), abs=1e-6)
    assert loop.gain_crossover_rad == pytest.approx(w_c, rel=1e-6)
    assert math.isinf(loop.gain_margin)  # phase tends to -180 deg but never crosses it


def test_pi_control_of_integrator_lag_agrees_with_python_control_on_the_transfer_function():
    # L = (Kp s + Ki) / (s^2 (2 s + 1)) with the plant gain 3 folded in: conditionally stable
    # only because the PI zero lifts the phase above -180 deg between two crossovers.
    kp, ki, gain, tau = 0.4, 0.05, 3.0, 2.0
    res = analyze_robustness(_integrator_lag(gain, tau), [PILoop(0, 0, 1, kp=kp, ki=ki)])
    L = control.tf([gain * kp, gain * ki], [tau, 1, 0, 0])
    gm, pm, sm, wpc, wgc, _ = control.stability_margins(L)
    omega = np.logspace(-4, 3, 20000)
    ms = np.max(1 / np.abs(1 + L(1j * omega)))
    loop = res.loops[0]
    assert res.stable == bool(np.all(control.feedback(L, 1).poles().real < 0))
    assert loop.phase_margin_deg == pytest.approx(pm, rel=1e-6)
    assert loop.gain_crossover_rad == pytest.approx(wgc, rel=1e-6)
    assert loop.sensitivity_peak == pytest.approx(ms, rel=1e-3)
    assert loop.gain_margin == pytest.approx(math.inf if not np.isfinite(gm) else max(gm, 1 / gm))
    # The closed-loop eigenvalues are the roots of 1 + L = 0.
    expected = np.sort_complex(np.roots(np.polyadd([tau, 1, 0, 0], [gain * kp, gain * ki])))
    assert np.allclose(np.sort_complex(np.array(res.eigenvalues)), expected, atol=1e-8)


def test_gain_margin_of_a_third_order_loop():
    # L = Kp / (s + 1)^3: phase crossover at w = sqrt(3), |L| = Kp / 8 there, so GM = 8 / Kp.
    A = np.array([[-1.0, 1, 0], [0, -1, 1], [0, 0, -1]])
    lin = _linear(A, [[0], [0], [1]], [[1, 0, 0]])
    res = analyze_robustness(lin, [PILoop(0, 0, 1, kp=2.0, ki=0.0)])
    assert res.loops[0].gain_margin == pytest.approx(4.0, rel=1e-6)
    assert res.loops[0].phase_crossover_rad == pytest.approx(math.sqrt(3), rel=1e-6)
    unstable = analyze_robustness(lin, [PILoop(0, 0, 1, kp=9.0, ki=0.0)])
    assert not unstable.stable and not unstable.meets_requirements
    assert unstable.verdict.startswith("UNSTABLE")


def test_wrong_loop_sign_is_unstable():
    lin = _linear([[-1.0]], [[1.0]], [[1.0]])
    assert analyze_robustness(lin, [PILoop(0, 0, 1, kp=1.0, ki=0.5)]).stable
    bad = analyze_robustness(lin, [PILoop(0, 0, -1, kp=1.0, ki=0.5)])
    assert not bad.stable and bad.slowest_rate > 0


def test_discrete_analysis_matches_python_control_c2d():
    dt, kp, ki = 0.5, 1.5, 0.6
    lin = _linear([[-0.5]], [[0.5]], [[1.0]])
    res = analyze_robustness(lin, [PILoop(0, 0, 1, kp=kp, ki=ki)], sample_time_s=dt)
    P = control.c2d(control.tf([0.5], [1, 0.5]), dt, "zoh")
    C = control.tf([kp, ki * dt - kp], [1, -1], dt)  # Kp + Ki dt / (z - 1), the engine's PI law
    _, pm, *_ = control.stability_margins(C * P)
    assert res.domain == "discrete"
    assert res.loops[0].phase_margin_deg == pytest.approx(pm, rel=1e-6)
    # The phase crosses -180 deg at the Nyquist frequency (z = -1), where L is real and negative;
    # python-control reports no crossover there, the analysis does.
    L_nyquist = complex(np.asarray((C * P)(-1.0)).reshape(-1)[0])
    assert L_nyquist.real < 0
    assert res.loops[0].gain_margin == pytest.approx(1 / abs(L_nyquist), rel=1e-9)
    assert res.loops[0].phase_crossover_rad == pytest.approx(math.pi / dt)
    cont = analyze_robustness(lin, [PILoop(0, 0, 1, kp=kp, ki=ki)])
    assert res.loops[0].phase_margin_deg < cont.loops[0].phase_margin_deg  # the hold costs phase
    # A gain that is fine in continuous time destabilizes the sampled loop.
    fast = [PILoop(0, 0, 1, kp=20.0, ki=0.0)]
    assert analyze_robustness(lin, fast).stable
    assert not analyze_robustness(lin, fast, sample_time_s=dt).stable


def test_decoupled_plant_gives_the_siso_margins_and_coupling_changes_them():
    A = np.diag([-1.0, -2.0])
    loops = [PILoop(0, 0, 1, kp=2.0, ki=1.0, name="a"), PILoop(1, 1, 1, kp=1.0, ki=1.0, name="b")]
    res = analyze_robustness(_linear(A, np.eye(2), np.eye(2)), loops)
    siso = analyze_robustness(_linear([[-1.0]], [[1.0]], [[1.0]]), [loops[0]])
    assert res.loops[0].phase_margin_deg == pytest.approx(siso.loops[0].phase_margin_deg, rel=1e-6)
    assert res.loops[0].sensitivity_peak == pytest.approx(siso.loops[0].sensitivity_peak, rel=1e-6)
    # With coupling, loop a's margin is read with loop b closed: compare with the hand-built
    # effective plant g11 - g12 k2 g21 / (1 + k2 g22).
    B = np.array([[1.0, 0.6], [0.8, 1.0]])
    coupled = analyze_robustness(_linear(A, B, np.eye(2)), loops)
    P = control.ss(A, B, np.eye(2), 0)
    g = [[control.ss2tf(P[i, j]) for j in range(2)] for i in range(2)]
    k2 = control.tf([1.0, 1.0], [1, 0])
    k1 = control.tf([2.0, 1.0], [1, 0])
    effective = g[0][0] - g[0][1] * k2 * g[1][0] / (1 + k2 * g[1][1])
    _, pm, *_ = control.stability_margins(k1 * effective)
    assert coupled.loops[0].phase_margin_deg == pytest.approx(pm, rel=1e-5)
    assert coupled.loops[0].phase_margin_deg != pytest.approx(res.loops[0].phase_margin_deg, rel=1e-3)


def test_disk_margin_of_a_siso_loop_matches_python_control():
    lin = _integrator_lag(2.0, 0.5)
    res = analyze_robustness(lin, [PILoop(0, 0, 1, kp=1.2, ki=0.3)])
    P, K = loop_systems(lin, [PILoop(0, 0, 1, kp=1.2, ki=0.3)])
    dm, dgm, dpm = control.disk_margins(K * P, np.logspace(-3, 3, 4000))
    assert res.disk_margin == pytest.approx(dm, rel=1e-3)
    assert 20 * math.log10(res.disk_gain_margin) == pytest.approx(dgm, rel=1e-3)  # python-control: dB
    assert res.disk_phase_margin_deg == pytest.approx(dpm, rel=1e-3)


def test_requirements_are_settable_and_named_in_the_verdict():
    lin = _integrator_lag()
    loops = [PILoop(0, 0, 1, kp=1.0, ki=0.0, name="y<-u")]  # PM 51.8 deg, Ms about 1.3
    assert analyze_robustness(lin, loops).meets_requirements
    strict = analyze_robustness(lin, loops, requirements=MarginRequirements(min_phase_margin_deg=60))
    assert not strict.meets_requirements and strict.stable
    assert "y<-u: phase margin 51.8 deg < 60 deg" in strict.verdict
    tight = analyze_robustness(lin, loops, requirements=MarginRequirements(max_sensitivity_peak=1.1))
    assert any("Ms" in v for v in tight.violations)
    with pytest.raises(UserInputError, match="min_gain_margin"):
        MarginRequirements(min_gain_margin=0.5)


def test_result_is_json_ready():
    import json

    res = analyze_robustness(_integrator_lag(), [PILoop(0, 0, 1, kp=1.0, ki=0.1)])
    text = json.dumps(res.to_dict())
    data = json.loads(text)
    assert data["stable"] is True and data["loops"][0]["gain_margin"] is None  # inf: no crossover
    assert len(data["eigenvalues"]) == 3


def test_bad_loops_are_refused():
    lin = _integrator_lag()
    with pytest.raises(UserInputError, match="cv_index"):
        analyze_robustness(lin, [PILoop(3, 0, 1, kp=1.0, ki=0.1)])
    with pytest.raises(UserInputError, match="sign"):
        PILoop(0, 0, 0, kp=1.0, ki=0.1)
    with pytest.raises(UserInputError, match="kp"):
        PILoop(0, 0, 1, kp=-1.0, ki=0.1)


def _gas_preheater_pi(initial):
    """The gas preheater and a two-loop PI spec with ``initial`` gains (Kp_P, Ki_P, Kp_T, Ki_T)."""
    from autoctl.controller.spec import ControllerSpec
    from autoctl.plant.adapter import load_plant

    plant = load_plant("examples/gas_preheater/gas_preheater_model.py")
    spec = ControllerSpec(
        loops=[{"cv": "P", "mv": "m_out", "sign": -1}, {"cv": "T", "mv": "Q", "sign": 1}],
        parameters=[{"name": n, "loop": i, "kind": k, "initial": v, "lower": 0.0, "upper": 10.0}
                    for (n, i, k), v in zip((("Kp_P", 0, "kp"), ("Ki_P", 0, "ki"), ("Kp_T", 1, "kp"),
                                             ("Ki_T", 1, "ki")), initial)],
    )
    return plant, spec


def test_loops_from_a_controller_spec(tmp_path):
    plant, spec = _gas_preheater_pi([1.0, 0.001, 2.0, 0.002])
    loops = pi_loops_from_spec(spec, plant, [1.0, 0.001, 2.0, 0.002])
    cvs, mvs = [c.name for c in plant.cvs], [m.name for m in plant.mvs]
    assert [(cvs[lp.cv_index], mvs[lp.mv_index], lp.sign, lp.kp, lp.ki) for lp in loops] == [
        ("P", "m_out", -1, 1.0, 0.001), ("T", "Q", 1, 2.0, 0.002)]
    with pytest.raises(UserInputError, match="theta"):
        pi_loops_from_spec(spec, plant, [1.0])


def test_a_fast_crossover_of_an_integrating_loop_is_found():
    # L = 50 Kp / s with a PI zero at Ki/Kp = 1e-3: the crossover at 50 rad/s lies far above every
    # plant mode (there is none but the integrator); PM is 90 deg less the zero's tiny lag.
    lin = _linear([[0.0]], [[50.0]], [[1.0]])
    res = analyze_robustness(lin, [PILoop(0, 0, 1, kp=1.0, ki=1e-3)])
    assert res.loops[0].gain_crossover_rad == pytest.approx(50.0, rel=1e-6)
    assert res.loops[0].phase_margin_deg == pytest.approx(90 - math.degrees(math.atan(1e-3 / 50.0)), abs=1e-6)


def test_the_margin_check_with_its_kept_plant_system_is_the_full_analysis():
    """MarginCheck builds the sampled plant once; each check must equal analyze_robustness from scratch."""
    from autoctl.analysis.linear import linearize
    from autoctl.analysis.robustness import MarginCheck

    plant, spec = _gas_preheater_pi([0.08, 0.002, 0.27, 0.06])
    linear, dt = linearize(plant), 0.25
    screen = MarginCheck(linear, spec, plant, sample_time_s=dt)
    rng = np.random.default_rng(1)
    for theta in spec.theta_initial * np.exp(rng.uniform(-1.5, 1.5, (6, 4))):
        fresh = analyze_robustness(linear, pi_loops_from_spec(spec, plant, theta), sample_time_s=dt, mimo=False)
        assert screen.check(theta) == fresh
