"""Trust region, margin screening and the robustness record through design()."""

from __future__ import annotations

import pytest

import autoctl
from autoctl.analysis.robustness import MarginRequirements
from autoctl.errors import UserInputError
from autoctl.orchestration.assessment import resolve_margin_requirements, resolve_penalize_fragile, resolve_trust_region
from autoctl.evidence.record import EvidenceRecord
from autoctl.tuning.trust_region import TrustRegionConfig
from support.plants import GAS_PREHEATER, REPO

FRAGILE_TANK = REPO / "tests" / "support" / "models" / "fragile_tank.py"
SHORT = {"budget": 14, "n_mesh": 2}


def test_option_resolution():
    assert resolve_trust_region(None, "paper") is None  # the paper's box and schedule, exactly
    assert resolve_trust_region(None, "simc") == TrustRegionConfig()
    assert resolve_trust_region(False, "simc") is None
    assert resolve_trust_region({"check_every": 3}, "paper").check_every == 3
    assert resolve_margin_requirements({"min_phase_margin_deg": 45}) == MarginRequirements(min_phase_margin_deg=45)
    assert resolve_penalize_fragile(None, "auto") and not resolve_penalize_fragile(None, "paper")
    with pytest.raises(UserInputError, match="trust_region.every"):
        resolve_trust_region({"every": 3}, "paper")
    with pytest.raises(UserInputError, match="margin_requirements"):
        resolve_margin_requirements("strict")
    with pytest.raises(UserInputError, match="penalize_fragile"):
        resolve_penalize_fragile("yes", "paper")


def test_bad_safeguard_options_are_refused_before_any_work(tmp_path):
    with pytest.raises(UserInputError, match="MarginRequirements.min_gain_margin"):
        autoctl.design(GAS_PREHEATER, out_dir=tmp_path, margin_requirements={"min_gain_margin": 0.5})
    assert not (tmp_path / "generated").exists()


@pytest.fixture(scope="module")
def gas_paper(tmp_path_factory):
    return autoctl.design(GAS_PREHEATER, out_dir=tmp_path_factory.mktemp("gp"), seed=3, preset="paper", **SHORT)


def test_paper_preset_keeps_its_box_and_records_margins_and_cv_changes(gas_paper):
    ev = EvidenceRecord.read(gas_paper.out_dir)
    assert ev.tuning.trust_region is None and len(ev.tuning.box_history) == 1
    assert ev.tuning.final_box_lower == ev.tuning.box_lower and ev.tuning.final_box_upper == ev.tuning.box_upper
    assert len(ev.tuning.best_interior) == 4
    for label in ("baseline", "optimized"):
        rob = ev.robustness[label]
        assert rob["domain"] == "discrete" and rob["sample_time_s"] == 0.25
        assert rob["stable"] is True and [lp["name"] for lp in rob["loops"]] == ["P<-m_out", "T<-Q"]
        assert gas_paper.robustness[label].verdict == rob["verdict"]
    assert ev.robustness["candidates_penalized"] is False
    # Any candidate on request, with the same analysis.
    again = gas_paper.margins(gas_paper.best_theta)
    assert again.verdict == gas_paper.robustness["optimized"].verdict
    assert gas_paper.margins(gas_paper.controller_spec.theta_initial).loops == gas_paper.robustness["baseline"].loops
    assert set(ev.cv_changes) == {"P", "T"}
    for cv, change in gas_paper.cv_changes.items():
        assert change.mae_best == pytest.approx(gas_paper.best_metrics.per_cv[cv].mae)
        assert change.worse == (change.mae_best > change.mae_baseline)
    text = gas_paper.write_report().markdown.read_text()
    section = text.split("## Robustness and per-CV change")[1].split("## Figures")[0]
    # loop names are table cells: "<" is escaped as an entity (it renders as "P<-m_out")
    assert "| baseline | P&lt;-m_out |" in section and "| optimized | T&lt;-Q |" in section
    assert "fixed box (trust region off)" in section


def test_fragile_candidates_are_penalized_like_failed_runs(tmp_path):
    # The integrating tank under PI: its sampled-loop phase margin is about 90 deg - Kp * dt / 2,
    # so a minimum of 82 deg caps Kp near 1.1, while J keeps falling as Kp rises. Kp = 10 x (the
    # upper seed point) is closed-loop unstable.
    common = dict(preset="paper", budget=14, n_mesh=2, kp_factors=(0.5, 10.0), jit=False, trust_region=False,
                  margin_requirements={"min_phase_margin_deg": 82.0})
    screened = autoctl.design(FRAGILE_TANK, out_dir=tmp_path / "screened", penalize_fragile=True, **common)
    evaluations = screened.evidence.tuning.evaluations
    fragile = [e for e in evaluations if e.failure_reason and e.failure_reason.startswith("fragile:")]
    assert fragile and all(e.failed and e.objective == 1e3 for e in fragile)
    unstable_seed = next(e for e in evaluations if e.phase == "seed" and e.theta[0] == pytest.approx(10.0))
    assert "closed loop unstable" in unstable_seed.failure_reason  # screened out, never simulated
    assert screened.robustness["optimized"].meets_requirements
    assert screened.evidence.robustness["candidates_penalized"] is True
    # Unscreened, the tuner buys J with fragility.
    free = autoctl.design(FRAGILE_TANK, out_dir=tmp_path / "free", penalize_fragile=False, **common)
    assert not free.robustness["optimized"].meets_requirements
    assert free.best_metrics.objective < screened.best_metrics.objective
    assert not any((e.failure_reason or "").startswith("fragile:") for e in free.evidence.tuning.evaluations)


def test_trust_region_moves_the_box_and_records_it(tmp_path):
    result = autoctl.design(FRAGILE_TANK, out_dir=tmp_path / "tr", preset="paper", budget=16, n_mesh=2, jit=False,
                            trust_region={"check_every": 2}, kp_factors=(0.5, 1.5))
    tuning = result.evidence.tuning
    assert tuning.trust_region["check_every"] == 2
    assert len(tuning.box_history) >= 2  # the best Kp of [0.5, 1.5] x lies on the upper face
    assert tuning.final_box_upper[0] > tuning.box_upper[0]
    assert len(result.tuning.records) == 16
    assert result.evidence.configuration["trust_region"]["check_every"] == 2
