"""The design adapter: operating points as derived source models, the option probe."""

from __future__ import annotations

import pytest

from autoctl.campaign.adapter import design_accepts, operating_point_model
from autoctl.campaign.spec import Campaign
from autoctl.plant.adapter import load_plant
from support.plants import GAS_PREHEATER


def _task(tmp_path, nominal):
    ops = [{"name": "op", "nominal": nominal}]
    (task,) = Campaign(out=str(tmp_path), plants=[str(GAS_PREHEATER)], operating_points=ops).expand()
    return task


def test_an_operating_point_is_a_derived_copy_whose_steady_state_is_solved_again(tmp_path):
    original = GAS_PREHEATER.read_text()
    task = _task(tmp_path, {"T_in": 303.15})
    derived = operating_point_model(task, tmp_path / "run")
    assert derived.parent == tmp_path / "run" / "plant" and derived.read_text().startswith(original)
    assert GAS_PREHEATER.read_text() == original  # the user's file is only read
    plant = load_plant(derived, solve_steady_state=True)
    nominal = load_plant(GAS_PREHEATER)
    assert plant.source_sha256 != nominal.source_sha256  # no shared artifact cache across operating points
    t_in = next(d for d in plant.disturbances if d.name == "T_in")
    assert t_in.nominal == pytest.approx(303.15)
    # Energy balance with m_in = m_out: T = T_in + Q / (m_in c_p) = 303.15 + 280 K.
    assert next(c for c in plant.cvs if c.name == "T").nominal == pytest.approx(583.15, abs=1e-6)
    # The mass inventory integrates (its steady state is undetermined): it stays near its declared value.
    m_new, m_old = plant.states[0].nominal, nominal.states[0].nominal
    assert abs(m_new - m_old) / m_old < 0.01
    assert operating_point_model(task, tmp_path / "run") == derived  # same text: not rewritten


def test_the_nominal_point_uses_the_users_file(tmp_path):
    (task,) = Campaign(out=str(tmp_path), plants=[str(GAS_PREHEATER)]).expand()
    assert operating_point_model(task, tmp_path / "run") == GAS_PREHEATER


def test_design_accepts_reads_the_installed_design():
    assert design_accepts("budget") and design_accepts("seed")
    assert not design_accepts("no_such_option")
