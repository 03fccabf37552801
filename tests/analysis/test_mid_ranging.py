"""The mid-ranging rule: chosen on a fast short-ranged MV with a slow spare one, and the VPC's SIMC gains."""

from __future__ import annotations

import numpy as np
import pytest

from autoctl import load_plant
from autoctl.analysis.linear import linearize
from autoctl.analysis.mid_ranging import VPC_SLOWDOWN, choose_mid_ranging
from autoctl.plant.normalized import NormalizedPlant
from tests.support.plants import EXAMPLES, TRIM_HEATER

DT = 0.1


def _choice(model, pairs, **kw):
    plant = load_plant(model)
    n = NormalizedPlant(plant)
    return choose_mid_ranging(linearize(plant), pairs, [c.name for c in plant.cvs], [m.name for m in plant.mvs],
                              n.u_bounds_n, dt=DT, **kw), plant


def test_the_trim_heater_gets_mid_ranging_with_the_loop_on_its_fast_mv():
    choice, plant = _choice(TRIM_HEATER, [{"cv": "T_tank", "mv": "u_steam"}])
    assert choice["chosen"] and choice["pairs"] == [{"cv": "T_tank", "mv": "Q_trim"}]
    vp = choice["valve_position"]
    assert (vp["fast_mv"], vp["slow_mv"], vp["sign"]) == ("Q_trim", "u_steam", -1)
    cand = choice["candidates"][0]
    # The fast channel is the tank alone (SIMC tau_c = 4 dt); the slow one adds the valve and the coil.
    assert cand["tau_c_fast"] == pytest.approx(4 * DT) and cand["speed_ratio"] > 2
    # Authority: 720 kJ/min of trim against 16000 kJ/min of steam, both over their whole range.
    assert cand["authority_ratio"] == pytest.approx(16000 / 720, rel=1e-6)
    # The VPC sees -G_s/G_f: the tank's lag cancels, the valve (2 min) and the coil (5 min) are left:
    # half rule tau_v = 5 + 1, theta_v = 1 + dt/2; k_v = k_s / k_f; SIMC PI at tau_c = 5 x the fast loop's.
    k = {m: cand["fits"][m]["gain"] for m in ("Q_trim", "u_steam")}
    k_v, tau_v, theta_v = k["u_steam"] / k["Q_trim"], 6.0, 1.0 + DT / 2
    tau_c = max(theta_v, VPC_SLOWDOWN * 4 * DT)
    kp = tau_v / (k_v * (tau_c + theta_v))
    assert choice["gains"]["kp"] == pytest.approx(kp, rel=1e-6)
    assert choice["gains"]["ki"] == pytest.approx(kp / min(tau_v, 4 * (tau_c + theta_v)), rel=1e-6)


def test_no_mid_ranging_where_no_spare_mv_is_both_slower_and_wider():
    # The four-input reactor: no pair of its MVs differs by 2x in both speed and range.
    model = EXAMPLES / "plantwide" / "reactor_four_inputs_model.py"
    choice, plant = _choice(model, [{"cv": "C_A_out", "mv": "q"}])
    assert not choice["chosen"] and choice["valve_position"] is None and "needs >= 2x both" in choice["reason"]
    forced, _ = _choice(model, [{"cv": "C_A_out", "mv": "q"}], force=True)
    assert forced["chosen"] and "(forced)" in forced["reason"]
    # A square plant has no spare MV at all.
    square, _ = _choice(EXAMPLES / "wood_berry" / "wood_berry_model.py", [{"cv": "x_D", "mv": "R"}, {"cv": "x_B", "mv": "S"}])
    assert not square["chosen"] and square["candidates"] == []
    assert np.isfinite(forced["gains"]["kp"]) and forced["gains"]["ki"] > 0
