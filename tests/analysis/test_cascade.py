"""The cascade rule (analysis/cascade.py): chosen where the MV moves a secondary measurement much faster
than its CV and a disturbance moves that measurement; its gains give a stable sampled loop; refused with
the reason in control terms elsewhere. The closed-loop eigenvalues of a cascade spec (spec_stability)
close the inner loop on the plant's measurement rows."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from autoctl.analysis.cascade import SPEED_RATIO, choose_cascade
from autoctl.analysis.linear import linearize
from autoctl.analysis.loop_stability import spec_stability
from autoctl.analysis.timescales import analyze_dynamics
from autoctl.controller import ControllerSpec
from autoctl.plant import load_plant

EXAMPLES = Path(__file__).parents[2] / "examples"
DT = 0.05


def _choice(plant, pairs, **kw):
    lin = linearize(plant)
    others = [{"sign": -1, "kp": 0.5, "ki": 0.05} for _ in pairs]
    return choose_cascade(lin, pairs, [c.name for c in plant.cvs], [m.name for m in plant.mvs],
                          [m.name for m in plant.measurements], others, dt=DT, slow_time=analyze_dynamics(plant).slow_time,
                          mv_room=[0.5] * plant.n_mvs, **kw)


@pytest.fixture(scope="module")
def reactor():
    return load_plant(EXAMPLES / "jacketed_reactor" / "jacketed_reactor_model.py").controlled_part()


def test_the_jacketed_reactor_gets_an_inner_loop_on_its_jacket_temperature(reactor):
    lin = linearize(reactor)
    assert lin.n_measurements == 1 and lin.measured().C.shape == (2, 3)
    choice = _choice(reactor, [{"cv": "T_reactor", "mv": "F_j"}])
    assert choice["chosen"] and choice["secondary"] == "T_jacket"
    assert choice["sign"] == -1 and choice["inner_sign"] == -1 and choice["secondary_gain"] < 0
    (candidate,) = choice["candidates"]
    assert candidate["speed_ratio"] >= SPEED_RATIO and candidate["disturbance_share"] > 0.1
    assert "corrects them before T_reactor sees them" in choice["reason"]
    # The outer gain keeps the MV's move on a 0.1 set-point step inside its room.
    assert choice["gains"]["kp_inner"] * choice["gains"]["kp"] * 0.1 <= 0.5 + 1e-9


def _cascade_spec(choice, scale=1.0):
    params = [{"name": f"{k}_T", "loop": 0, "kind": k, "initial": v * scale, "lower": v * scale / 100,
               "upper": v * scale * 100} for k, v in choice["gains"].items()]
    return ControllerSpec.model_validate({
        "loops": [{"cv": "T_reactor", "mv": "F_j", "sign": choice["sign"], "structure": "cascade",
                   "secondary": choice["secondary"], "inner_sign": choice["inner_sign"]}],
        "parameters": params})


def test_the_chosen_gains_are_stable_and_the_eigenvalues_see_the_inner_loop(reactor):
    choice = _choice(reactor, [{"cv": "T_reactor", "mv": "F_j"}])
    spec = _cascade_spec(choice)
    stable = spec_stability(reactor, spec, spec.theta_initial, DT)
    assert stable.stable and len(stable.eigenvalues_z) == 3 + 2 + 1  # plant, two integrators, the held MV
    theta = spec.theta_initial.copy()
    theta[2] *= 60.0  # an inner gain far past the sampled loop's limit
    assert not spec_stability(reactor, spec, theta, DT).stable


def test_no_cascade_without_a_disturbance_at_the_measurement_or_without_one_at_all(reactor):
    monitored = load_plant(EXAMPLES / "plantwide" / "reactor_monitored_model.py").controlled_part()
    choice = _choice(monitored, [{"cv": "C_A_out", "mv": "T_c"}])
    assert not choice["chosen"] and "a cascade needs" in choice["reason"] and choice["gains"] is None
    assert _choice(monitored, [{"cv": "C_A_out", "mv": "T_c"}], force=True)["chosen"]
    plain = load_plant(EXAMPLES / "cstr_unstable" / "cstr_model.py").controlled_part()
    assert "no secondary measurement" in _choice(plain, [{"cv": plain.cvs[0].name, "mv": plain.mvs[0].name}])["reason"]


def test_a_cascade_is_broken_at_its_mv_for_its_margins_and_the_python_control_export_refuses_it(reactor):
    from autoctl.analysis.robustness import analyze_robustness, loop_systems, pi_loops_from_spec
    from autoctl.errors import ExportError
    from autoctl.export.python_control import control_systems

    choice = _choice(reactor, [{"cv": "T_reactor", "mv": "F_j"}])
    spec = _cascade_spec(choice)
    loops = pi_loops_from_spec(spec, reactor)
    assert loops[0].measurement_names == ("T_jacket",)
    result = analyze_robustness(linearize(reactor), loops, sample_time_s=DT)
    assert result.stable and result.meets_requirements
    # The inner loop was designed for Ms <= 1.4; at the MV the whole loop (inner and outer) is what is read.
    P, K = loop_systems(linearize(reactor), loops, sample_time_s=DT)
    assert (P.noutputs, K.ninputs) == (2, 2)
    # Reference: the phase of L = K P at its gain crossings on a dense grid (python-control's
    # stability_margins reports spurious crossings on this loop, as robustness.py's docstring warns).
    w = np.logspace(-4, np.log10(np.pi / DT * 0.9999), 20000)
    L = np.asarray((K * P)(np.exp(1j * w * DT))).ravel()
    crossings = np.nonzero(np.diff(np.sign(np.abs(L) - 1.0)))[0]
    pm = min(180.0 + np.degrees(np.angle(L[k])) for k in crossings)
    assert result.loops[0].phase_margin_deg == pytest.approx(pm, abs=0.5)
    with pytest.raises(ExportError, match="loops\\[0\\].structure"):
        control_systems(reactor, spec, spec.theta_initial, DT)
