"""design(strategies=...): a piece of your own consumed by the controller spec, a hand-written pairing."""

from __future__ import annotations

import hashlib

import pytest
from pydantic import BaseModel, ConfigDict, Field

import autoctl
from autoctl.errors import ArtifactRejected, UserInputError
from autoctl.strategies import ControllerSpecStrategy, PairingStrategy, Strategy, TaskSpec
from support.plants import GAS_PREHEATER

SHORT = {"budget": 12, "n_mesh": 0}  # 1 initial + 8 seed + 3 BO for two loops


class InitialGains(BaseModel):
    """The result of the custom piece: one initial (Kp, Ki) for every loop."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    kp: float = Field(gt=0)
    ki: float = Field(gt=0)


class InitialGainsStrategy(Strategy):
    """A fourth piece, hand-written: initial gains chosen from the pairing's probed gains."""

    task = TaskSpec("initial_gains", "initial_gains.py", "choose_gains", ("choose_gains",), ("pairing",))
    result_model = InitialGains
    what = "initial gains"

    def run(self, ctx, pairing):
        # Half the paper's Kp on the weaker loop's scale: a deterministic function of the probes.
        weakest = min(abs(pairing["gain_matrix"][ctx.cv_names.index(p["cv"])][ctx.mv_names.index(p["mv"])])
                      for p in pairing["pairs"])
        return {"kp": 0.8, "ki": 0.002 if weakest > 0 else 0.001}

    def check(self, result, plant, upstream, options):
        if result.ki > result.kp:
            raise ArtifactRejected("semantics", "ki above kp is not a conservative start.")
        return result


class SpecFromInitialGains(ControllerSpecStrategy):
    """The built-in controller spec, generated (template backend, sandbox), reading the custom piece."""

    def __init__(self) -> None:
        super().__init__(reads=("pairing", "initial_gains"))

    def offline_text(self) -> str:
        text = super().offline_text()
        for old, new in (("def build_controller_spec(ctx, pairing):", "def build_controller_spec(ctx, pairing, initial_gains):"),
                         ("kp, ki = PAPER_KP, PAPER_KI", 'kp, ki = initial_gains["kp"], initial_gains["ki"]')):
            assert old in text
            text = text.replace(old, new)
        return text


class PhysicalPairing(PairingStrategy):
    """A hand-written pairing: pressure on the outlet flow, temperature on the heat input."""

    def run(self, ctx):
        probe = ctx.probe_gains()
        return {"pairs": [{"cv": "P", "mv": "m_out"}, {"cv": "T", "mv": "Q"}], "gain_matrix": probe["G_u"],
                "disturbance_gain_matrix": probe["G_d"], "rga": [[1.0, 0.0], [0.0, 1.0]], "niederlinski_index": 1.0,
                "probe": probe["settings"], "probe_horizon_s": probe["horizon_s"],
                "rationale": "by physics: the outlet valve sets the pressure, the heater the temperature"}


class CrossedPairing(PhysicalPairing):
    def run(self, ctx):
        raw = super().run(ctx)
        return {**raw, "pairs": [{"cv": "P", "mv": "Q"}, {"cv": "T", "mv": "m_out"}]}


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("strategy_cache")


def test_a_custom_piece_is_consumed_by_the_generated_controller_spec(tmp_path, cache_dir):
    # The paper preset: the custom piece replaces its constant gains (the template's paper branch).
    result = autoctl.design(GAS_PREHEATER, out_dir=tmp_path / "custom", cache_dir=cache_dir, seed=1, preset="paper",
                            strategies=[SpecFromInitialGains(), InitialGainsStrategy()], **SHORT)

    assert result.results["initial_gains"] == InitialGains(kp=0.8, ki=0.002)
    spec = result.controller_spec
    assert [p.initial for p in spec.parameters] == [0.8, 0.002, 0.8, 0.002]
    # The pieces ran in dependency order (the custom one before the spec that reads it), the custom
    # piece in-process, the spec as a generated module in the sandbox.
    attempts = [(a["task"], a["backend"]) for a in result.evidence.generation_attempts]
    assert attempts == [("pairing", "template"), ("initial_gains", "hand-written"),
                        ("controller_spec", "template"), ("scenario", "template")]
    module = (tmp_path / "custom" / "generated" / "controller_strategy.py").read_text()
    assert "def build_controller_spec(ctx, pairing, initial_gains):" in module
    assert set(result.evidence.module_hashes) == {"pairing", "initial_gains", "controller_spec", "scenario"}
    assert len(result.tuning.records) == SHORT["budget"]
    # The box is centred on the custom initial gains.
    assert result.evidence.tuning.box_lower[0] == pytest.approx(0.8 * 0.5)


def test_a_hand_written_pairing_replaces_the_generated_one(tmp_path, cache_dir):
    result = autoctl.design(GAS_PREHEATER, out_dir=tmp_path / "hand", cache_dir=cache_dir, seed=1,
                            strategies=[PhysicalPairing()], **SHORT)

    assert [(p.cv, p.mv) for p in result.pairing.pairs] == [("P", "m_out"), ("T", "Q")]
    first = result.evidence.generation_attempts[0]
    assert (first["task"], first["backend"], first["ok"]) == ("pairing", "hand-written", True)
    assert not (tmp_path / "hand" / "generated" / "pairing_strategy.py").exists()  # nothing generated for it
    expected = hashlib.sha256(PhysicalPairing().source_text().encode()).hexdigest()
    assert result.evidence.module_hashes["pairing"] == expected
    # The reported interaction measures were not trusted: recomputed from the re-probed gains.
    assert result.pairing.rga != [[1.0, 0.0], [0.0, 1.0]]
    assert result.pairing.niederlinski_index != 1.0


def test_a_hand_written_result_that_fails_validation_names_the_strategy(tmp_path):
    with pytest.raises(UserInputError, match=r"strategies\['pairing'\].*negative relative gain"):
        autoctl.design(GAS_PREHEATER, out_dir=tmp_path / "crossed", strategies=[CrossedPairing()], **SHORT)
    # Refused before any tuning: no evaluation was logged.
    assert not (tmp_path / "crossed" / "evaluations.jsonl").exists()


def test_strategies_that_do_not_fit_together_are_refused_before_any_work(tmp_path):
    class Orphan(InitialGainsStrategy):
        task = TaskSpec("orphan", "orphan.py", "choose_gains", ("choose_gains",), ("nothing_provides_this",))

    with pytest.raises(UserInputError, match=r"reads \['nothing_provides_this'\]"):
        autoctl.design(GAS_PREHEATER, out_dir=tmp_path / "o", strategies=[Orphan()])
    with pytest.raises(UserInputError, match="more than one strategy is named"):
        autoctl.design(GAS_PREHEATER, out_dir=tmp_path / "o", strategies=[PhysicalPairing(), PhysicalPairing()])
    with pytest.raises(UserInputError, match="expected a Strategy object"):
        autoctl.design(GAS_PREHEATER, out_dir=tmp_path / "o", strategies=["pairing"])
    assert not (tmp_path / "o").exists()


def test_the_controller_spec_strategy_takes_a_decoupling_choice():
    from autoctl.plant import load_plant
    from autoctl.strategies import DesignOptions

    plant = load_plant(GAS_PREHEATER)
    assert ControllerSpecStrategy().task_values(plant, DesignOptions())["decoupling"] == "auto"
    assert ControllerSpecStrategy(decoupling="off").task_values(plant, DesignOptions())["decoupling"] == "off"
    with pytest.raises(UserInputError, match="decoupling"):
        ControllerSpecStrategy(decoupling="dynamic")


def test_the_controller_spec_strategy_takes_a_mid_ranging_choice():
    from autoctl.plant import load_plant
    from autoctl.strategies import DesignOptions

    plant = load_plant(GAS_PREHEATER)
    assert ControllerSpecStrategy().task_values(plant, DesignOptions())["mid_ranging"] == "auto"
    assert ControllerSpecStrategy(mid_ranging="off").task_values(plant, DesignOptions())["mid_ranging"] == "off"
    with pytest.raises(UserInputError, match="mid_ranging"):
        ControllerSpecStrategy(mid_ranging="sometimes")


def test_the_controller_spec_strategy_takes_a_feedforward_choice():
    from autoctl.plant import load_plant
    from autoctl.strategies import DesignOptions

    plant = load_plant(GAS_PREHEATER)
    assert ControllerSpecStrategy().task_values(plant, DesignOptions())["feedforward"] == "auto"
    assert ControllerSpecStrategy(feedforward="static").task_values(plant, DesignOptions())["feedforward"] == "static"
    with pytest.raises(UserInputError, match="feedforward"):
        ControllerSpecStrategy(feedforward="dynamic")


@pytest.mark.parametrize("tau_d, structure", [(1.0, "pi_leadlag"), (4.0, "pi")])
def test_the_template_writes_a_lead_lag_where_the_disturbance_acts_on_another_time_scale(tmp_path, tau_d, structure):
    from autoctl.backends.template import TemplateBackend
    from autoctl.generation.pipeline import run_design_generation
    from autoctl.plant import load_plant
    from autoctl.strategies import DesignOptions
    from support.modules import prompt_metadata
    from support.plants import write_fast_disturbance

    plant = load_plant(write_fast_disturbance(tmp_path, tau_d=tau_d))
    outcome = run_design_generation(plant, TemplateBackend(), workdir=tmp_path / "gen", metadata=prompt_metadata(plant),
                                    options=DesignOptions(preset="auto", dt_control_s=0.1))
    spec = outcome.controller_spec
    assert spec.structures == [structure]
    if structure == "pi_leadlag":
        loop = spec.loops[0]
        assert (loop.disturbance, loop.feedforward_sign, loop.lead_time_s, loop.lag_time_s) == ("w", -1, 5.0, 1.0)
        assert spec.feedforward == [] and "kff" in [p.kind for p in spec.parameters]
        assert "lead-lag feedforward from w" in spec.rationale
    else:  # 5 s against 4 s: one time scale, the static inversion
        assert [r.mv for r in spec.feedforward] == ["u"]
    static = run_design_generation(plant, TemplateBackend(), workdir=tmp_path / "static", metadata=prompt_metadata(plant),
                                   options=DesignOptions(preset="auto", dt_control_s=0.1),
                                   strategies=[ControllerSpecStrategy(feedforward="static")])
    assert static.controller_spec.structures == ["pi"] and len(static.controller_spec.feedforward) == 1
