"""Initial PID gains: SIMC PID from a half-rule fit, and a pairing that mixes a PID loop (two unstable
poles) with a PI loop, stable with every loop closed."""

from __future__ import annotations

import numpy as np
import pytest

from autoctl.analysis.linear import linearize
from autoctl.analysis.pid_rules import mixed_pid_gains, simc_pid, stable_sopdt_fit
from autoctl.analysis.robustness import PILoop, analyze_robustness
from autoctl.errors import DesignError
from autoctl.plant import load_plant
from tests.support.plants import write_state_space

#: y0 <- u0 has the unstable pair 1 / ((s - 1)(s - 2)); y1 <- u1 is a first-order lag that also sees x0.
MIXED = ([[0, 1, 0], [-2, 3, 0], [0.2, 0, -1]], [[0, 0], [1, 0], [0, 1]], [[1, 0, 0], [0, 0, 1]])
PAIRS = [{"cv": "y0", "mv": "u0"}, {"cv": "y1", "mv": "u1"}]


def test_simc_pid_is_the_series_rule_in_parallel_form(tmp_path):
    lin = linearize(load_plant(write_state_space(tmp_path, [[-1.0, 0.0], [1.0, -0.2]], [[1.0], [0.0]],
                                                 [[0.0, 1.0]], u_half_range=5.0)))
    k, tau1, tau2, theta = stable_sopdt_fit(lin, 0, 0, dt=0.1)
    assert (k, tau1, tau2, theta) == pytest.approx((25.0, 5.0, 1.0, 0.05))
    g = simc_pid((k, tau1, tau2, theta), tau_c=1.0)
    kc, ti = tau1 / (k * 1.05), min(tau1, 4 * 1.05)
    assert g["kp"] == pytest.approx(kc * (1 + tau2 / ti)) and g["ki"] == pytest.approx(kc / ti)
    assert g["kd"] == pytest.approx(kc * tau2) and g["derivative_filter_s"] == pytest.approx(tau2 / 10)


def test_mixed_pairing_gets_pid_on_the_unstable_pair_and_pi_elsewhere(tmp_path):
    plant = load_plant(write_state_space(tmp_path, *MIXED, u_half_range=5.0, name="mixed"))
    lin, names = linearize(plant), ([c.name for c in plant.cvs], [m.name for m in plant.mvs])
    out = mixed_pid_gains(lin, PAIRS, dt=0.01, cv_names=names[0], mv_names=names[1],
                          refusal=DesignError("PI refused"), settling_windows={"y1": (None, 3.0)})
    assert out["method"] == "pid_placement+rules"
    pid, pi = out["loops"]
    assert pid["structure"] == "pid" and pid["kd"] > 0 and "2 unstable poles" in pid["reason"]
    assert pi["structure"] == "pi" and "kd" not in pi
    # The PI loop's tau_c comes from its settling goal: (2/3 x 3 - theta) / 3.9.
    assert pi["tau_c"] == pytest.approx((2.0 - 0.005) / 3.9, rel=1e-6)
    loops = [PILoop(0, 0, pid["sign"], pid["kp"], pid["ki"], kd=pid["kd"], derivative_filter_s=pid["derivative_filter_s"]),
             PILoop(1, 1, pi["sign"], pi["kp"], pi["ki"])]
    assert analyze_robustness(lin, loops, sample_time_s=0.01).stable


def test_a_pairing_without_an_unstable_pair_keeps_the_pi_refusal(tmp_path):
    plant = load_plant(write_state_space(tmp_path, [[-1.0]], [[1.0]], [[1.0]], name="first"))
    with pytest.raises(DesignError, match="PI refused"):
        mixed_pid_gains(linearize(plant), [{"cv": "y0", "mv": "u0"}], dt=0.1, cv_names=["y0"], mv_names=["u0"],
                        refusal=DesignError("PI refused"))


def _tf_model(num, den):
    from scipy.signal import tf2ss

    from autoctl.analysis.linear import LinearModel

    A, B, C, D = tf2ss(np.asarray(num, float), np.asarray(den, float))
    n = A.shape[0]
    return LinearModel(A=A, B=B, Bd=np.zeros((n, 0)), C=C, D=D, Dd=np.zeros((1, 0)))


@pytest.mark.parametrize("den, reason", [
    (np.polymul([1, -1], [2, 1]), "has an unstable pole and no decentralized PI"),             # 1 / ((s - 1)(2 s + 1))
    (np.polymul(np.polymul([1, -1], [0.5, -1]), [0.1, 1]), "2 unstable poles"),                # two unstable + a lag
])
def test_unstable_channels_with_lags_get_pid_tried_before_a_refusal(den, reason):
    from autoctl.analysis.pi_rules import auto_pi_gains
    from autoctl.analysis.pid_rules import mixed_pid_gains
    from autoctl.errors import DesignError

    lin = _tf_model([1.0], den)
    kw = dict(dt=0.01, cv_names=["y"], mv_names=["u"])
    with pytest.raises(DesignError) as refused:
        auto_pi_gains(lin, [{"cv": "y", "mv": "u"}], **kw)
    out = mixed_pid_gains(lin, [{"cv": "y", "mv": "u"}], refusal=refused.value, **kw)
    assert out["loops"][0]["structure"] == "pid" and reason in out["loops"][0]["reason"]
    assert out["closed_loop"]["stable"]
