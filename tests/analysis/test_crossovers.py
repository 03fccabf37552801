"""One loop's crossovers from its exact frequency response, against textbook figures and python-control."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from autoctl.analysis.crossovers import disk_to_gain_phase, frequency_response, single_loop_margins


def test_the_textbook_integrating_loop():
    L = control.ss(control.tf([1.0], [1.0, 1.0, 0.0]))  # 1 / (s (s + 1)) under unit P control
    m = single_loop_margins(L, "y<-u", discrete=False, omega=np.logspace(-3, 3, 800))
    assert m.phase_margin_deg == pytest.approx(51.827, abs=1e-3) and math.isinf(m.gain_margin)
    assert m.gain_crossover_rad == pytest.approx(0.78615, abs=1e-5) and m.phase_crossover_rad is None


def test_a_third_order_loop_matches_python_control():
    L = control.ss(control.tf([4.0], [1.0, 3.0, 3.0, 1.0]))  # 4 / (s + 1)^3
    m = single_loop_margins(L, "loop", discrete=False, omega=np.logspace(-3, 3, 800))
    gm, pm, _, wpc, wgc, _ = control.stability_margins(L)
    assert m.gain_margin == pytest.approx(gm, rel=1e-9) and m.phase_margin_deg == pytest.approx(pm, rel=1e-9)
    assert m.phase_crossover_rad == pytest.approx(wpc, rel=1e-9) and m.gain_crossover_rad == pytest.approx(wgc, rel=1e-9)
    assert m.sensitivity_peak >= 1 / (1 - 1 / gm) - 1e-9  # Ms is at least what the gain margin implies


def test_the_batched_response_equals_python_control_and_disk_margins_convert():
    sys = control.ss(control.tf([1.0, 2.0], [1.0, 0.5, 4.0]), dt=0.1)
    omega = np.array([0.1, 1.0, 10.0])
    ours = frequency_response(sys, omega).reshape(-1)
    theirs = np.array([complex(sys(np.exp(1j * w * 0.1))) for w in omega])
    assert np.allclose(ours, theirs, rtol=1e-12)
    gain, phase = disk_to_gain_phase(0.5)
    assert gain == pytest.approx(5 / 3) and phase == pytest.approx(math.degrees(2 * math.atan(0.25)))
    assert disk_to_gain_phase(2.0) == (math.inf, 90.0) and all(map(math.isnan, disk_to_gain_phase(math.nan)))
