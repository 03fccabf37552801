"""What may differ between two runs of one design: one definition for the campaign, the refactor check
and the fault bench."""

from __future__ import annotations

from autoctl.evidence.comparison import comparable, differences, dropped_keys


def _run(**changes) -> dict:
    run = {"created_utc": "2026-12-25T10:00:00", "plant": {"source_path": "/a/model.py", "source_sha256": "ab"},
           "generation_attempts": [{"task": "pairing", "ok": False, "response_sha256": "x"},
                                   {"task": "pairing", "ok": True, "response_sha256": "y", "cached": False,
                                    "validation_time_s": 0.2, "module_hashes": {"pairing": "m1"}}],
           "evaluations": [{"record": {"theta": [1.0, 2.0], "J": 0.5, "wall_time_s": 0.1}, "chain": "c1"}],
           "stages": [{"name": "optimize", "summary": {"resumed_from": 0, "log_notices": []}}]}
    for key, value in changes.items():
        run[key] = value
    return run


def test_timings_paths_and_the_timed_chain_never_count():
    a, b = _run(), _run(created_utc="2027-01-01")
    b["plant"]["source_path"] = "/b/model.py"
    b["evaluations"][0]["chain"] = "c2"
    b["evaluations"][0]["record"]["wall_time_s"] = 9.0
    assert differences(comparable(a), comparable(b)) == []


def test_run_history_counts_unless_across_a_resume():
    a, b = _run(), _run()
    b["generation_attempts"] = [dict(a["generation_attempts"][1], cached=True)]  # replayed from the cache
    b["stages"][0]["summary"]["resumed_from"] = 7
    assert differences(comparable(a), comparable(b)) != []
    assert differences(comparable(a, across_resume=True), comparable(b, across_resume=True)) == []


def test_generated_text_counts_unless_asked_and_numbers_always_count():
    a, b = _run(), _run()
    b["generation_attempts"][1]["module_hashes"] = {"pairing": "m2"}
    assert differences(comparable(a), comparable(b)) == [
        "generation_attempts[1].module_hashes.pairing: m1 != m2"]
    assert differences(comparable(a, generated_text=True), comparable(b, generated_text=True)) == []
    b["evaluations"][0]["record"]["theta"] = [1.0, 2.0000001]
    assert differences(comparable(a, generated_text=True), comparable(b, generated_text=True)) == [
        "evaluations[0].record.theta[1]: 2.0 != 2.0000001"]
    assert "module_hashes" in dropped_keys(generated_text=True) and "cached" in dropped_keys(across_resume=True)


def test_the_comparison_is_exact_in_type_and_names_a_side_for_a_missing_key():
    assert differences({"J": 1}, {"J": 1.0}) == ["J: 1 != 1.0"]
    assert differences({"x": [1, 2]}, {"x": [1]}) == ["x: length 2 != 1"]
    assert differences({}, {"new": 1}, names=("before", "after")) == ["new: only in after"]
    assert len(differences({"a": 1, "b": 2, "c": 3}, {"a": 0, "b": 0, "c": 0}, limit=2)) == 2
