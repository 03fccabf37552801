"""The artifact cache: a rerun replays validated modules without asking the backend.

The cache being replayed is the one the shared gas-preheater template design filled; every test
works on its own copy. A ``ScriptedBackend`` with an empty script *named like the template
backend* (the name is part of the key) proves that a hit makes no backend call: any call raises.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import pytest

from autoctl.backends.scripted import ScriptedBackend
from autoctl.backends.template import TEMPLATE_VERSION, TemplateBackend
from autoctl.errors import BackendError
from autoctl.generation.cache import ArtifactCache, cache_key
from autoctl.generation.pipeline import run_design_generation
from autoctl.strategies.base import DesignOptions
from support.modules import SYNTAX_ERROR_PAIRING, TASK_NAMES, example_plant, template_design

KEY_FIELDS = dict(task="pairing", prompt_hash="p" * 64, backend="template", upstream_hashes={}, plant_hash="h" * 64)


@pytest.fixture(scope="module")
def design():
    return template_design("gas_preheater")


@pytest.fixture
def cache_copy(design, tmp_path) -> Path:
    return Path(shutil.copytree(design.cache_dir, tmp_path / "cache"))


def entries(cache_dir: Path) -> dict[str, dict]:
    """Cache entries by task name."""
    out = {}
    for path in sorted(cache_dir.glob("*.json")):
        entry = json.loads(path.read_text())
        out[entry["task"]] = {**entry, "_path": path}
    return out


def empty_template_named_backend() -> ScriptedBackend:
    return ScriptedBackend([], name="template")


def rerun(design, cache_dir: Path, workdir: Path, backend, **overrides):
    kwargs = dict(workdir=workdir, metadata=design.metadata, options=design.options, cache_dir=cache_dir)
    kwargs.update(overrides)
    return run_design_generation(example_plant(design.plant_name), backend, **kwargs)


# ---------------------------------------------------------------------- hits
def test_cache_holds_one_validated_entry_per_task(design):
    cached = entries(design.cache_dir)
    assert sorted(cached) == sorted(TASK_NAMES)
    for task in TASK_NAMES:
        assert cached[task]["source"] == design.module_texts[task]
        assert cached[task]["backend"] == "template" and cached[task]["model"] == f"template-v{TEMPLATE_VERSION}"
        assert cached[task]["prompt_sha256"] == design.outcome.prompt_hashes[task]


def test_rerun_with_cache_makes_no_backend_call_and_gives_identical_artifacts(design, cache_copy, tmp_path):
    backend = empty_template_named_backend()
    out = rerun(design, cache_copy, tmp_path / "work", backend)
    first = design.outcome

    assert backend.requests == []
    assert out.pairing == first.pairing
    assert out.controller_spec == first.controller_spec
    assert out.scenario == first.scenario
    assert out.module_hashes == first.module_hashes
    assert out.prompt_hashes == first.prompt_hashes  # prompts are stable across runs
    for task in TASK_NAMES:
        assert Path(out.modules[task]).read_text() == design.module_texts[task]
    # Replays keep the attempts that produced them (numbers, tokens, cost, hashes), marked cached;
    # the module is still re-validated (in the sandbox).
    assert [(a.task, a.attempt, a.ok, a.cached) for a in out.attempts] == [(t, 1, True, True) for t in TASK_NAMES]
    assert all(a.model == f"template-v{TEMPLATE_VERSION}" and a.validation_time_s > 0 for a in out.attempts)
    accounting = [(a.task, a.attempt, a.prompt_sha256, a.response_sha256, a.prompt_tokens, a.completion_tokens,
                   a.cost_usd) for a in out.attempts]
    assert accounting == [(a.task, a.attempt, a.prompt_sha256, a.response_sha256, a.prompt_tokens,
                           a.completion_tokens, a.cost_usd) for a in first.attempts]
    assert sorted(p.name for p in cache_copy.iterdir()) == sorted(p.name for p in design.cache_dir.iterdir())


# ---------------------------------------------------------------------- misses
@pytest.mark.parametrize(
    "change",
    ["metadata", "plant_hash", "backend_name"],
)
def test_a_changed_prompt_plant_or_backend_misses(design, cache_copy, tmp_path, change):
    plant = example_plant(design.plant_name)
    backend = empty_template_named_backend()
    kwargs = {}
    if change == "metadata":  # embedded in every prompt: a different prompt hash
        kwargs["metadata"] = {**design.metadata, "description": "a different description"}
    elif change == "plant_hash":
        plant = dataclasses.replace(plant, source_sha256="0" * 64)
    else:
        backend = ScriptedBackend([], name="litellm:openai/another-model")

    with pytest.raises(BackendError, match="ran out of responses"):
        run_design_generation(plant, backend, workdir=tmp_path / "work", metadata=kwargs.get("metadata", design.metadata),
                              options=design.options, cache_dir=cache_copy)
    # The miss asked the backend for the very first task.
    assert [(r.task_name, r.attempt) for r in backend.requests] == [("pairing", 1)]


def test_a_cached_module_that_fails_revalidation_is_regenerated(design, cache_copy, tmp_path):
    pairing_entry = entries(cache_copy)["pairing"]
    damaged = {k: v for k, v in pairing_entry.items() if k != "_path"}
    damaged["source"] = SYNTAX_ERROR_PAIRING
    pairing_entry["_path"].write_text(json.dumps(damaged))
    backend = TemplateBackend()

    out = rerun(design, cache_copy, tmp_path / "work", backend)

    assert [r.task_name for r in backend.requests] == ["pairing"]  # downstream entries still hit
    first = out.attempts[0]
    assert (first.task, first.attempt, first.cached, first.ok, first.error_stage) == ("pairing", 0, True, False, "syntax")
    assert first.error_reason.startswith("cached artifact failed re-validation: ")
    assert [(a.task, a.attempt, a.cached, a.ok) for a in out.attempts[1:]] == [
        ("pairing", 1, False, True), ("controller_spec", 1, True, True), ("scenario", 1, True, True)]
    assert out.pairing == design.outcome.pairing
    assert entries(cache_copy)["pairing"]["source"] == design.module_texts["pairing"]  # the entry is repaired


def test_a_changed_design_option_misses(design, cache_copy, tmp_path):
    backend = TemplateBackend()
    out = rerun(design, cache_copy, tmp_path / "work", backend, options=DesignOptions(anti_windup="none"))
    assert out.controller_spec.anti_windup.kind == "none"
    assert "controller_spec" in [r.task_name for r in backend.requests]


# ---------------------------------------------------------------------- the key and the folder
@pytest.mark.parametrize(
    ("field", "value"),
    [("task", "scenario"), ("prompt_hash", "q" * 64), ("backend", "litellm:openai/gpt-4o-mini"),
     ("upstream_hashes", {"pairing": "u" * 64}), ("plant_hash", "i" * 64)],
)
def test_every_field_is_part_of_the_key(field, value):
    assert cache_key(**{**KEY_FIELDS, field: value}) != cache_key(**KEY_FIELDS)


def test_key_is_deterministic_and_order_independent():
    a = cache_key(**{**KEY_FIELDS, "upstream_hashes": {"pairing": "1", "controller_spec": "2"}})
    b = cache_key(**{**KEY_FIELDS, "upstream_hashes": {"controller_spec": "2", "pairing": "1"}})
    assert a == b and len(a) == 64 and int(a, 16) >= 0


def test_artifact_cache_round_trip_and_damaged_entries(tmp_path):
    cache = ArtifactCache(tmp_path / "nested" / "cache")
    assert cache.get("k") is None
    path = cache.put("k", {"task": "pairing", "source": "x = 1\n"})
    assert path == tmp_path / "nested" / "cache" / "k.json"
    assert cache.get("k") == {"task": "pairing", "source": "x = 1\n"}
    assert [p.name for p in path.parent.iterdir()] == ["k.json"]  # no temporary files left behind
    path.write_text('{"task": "pairing", "sour')  # a crash mid-write elsewhere, or disk damage
    assert cache.get("k") is None
