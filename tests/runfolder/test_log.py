"""evaluations.jsonl: checksummed, chained records; torn, duplicated, garbage and edited lines."""

from __future__ import annotations

import json

import pytest

from autoctl.evidence.record import EvaluationRecord
from autoctl.runfolder import EvaluationLog

CONFIG = "c" * 64


def record(index: int, objective: float | None = None) -> EvaluationRecord:
    return EvaluationRecord(index=index, phase="bo", theta=[1.0 + index, 0.001], objective=objective or 1.0 / (index + 1),
                            incumbent=1.0 / (index + 1))


@pytest.fixture
def log(tmp_path) -> EvaluationLog:
    log = EvaluationLog(tmp_path / "evaluations.jsonl")
    log.start(CONFIG, [record(0), record(1)])
    for i in range(2, 6):
        log.append(record(i))
    return log


def lines(log: EvaluationLog) -> list[bytes]:
    return log.path.read_bytes().split(b"\n")[:-1]


def write_lines(log: EvaluationLog, content: list[bytes], tail: bytes = b"\n") -> None:
    log.path.write_bytes(b"\n".join(content) + tail)


def test_a_clean_log_reads_back_every_record(log):
    readout = log.inspect()
    assert [r.index for r in readout.records] == list(range(6))
    assert readout.configuration_sha256 == CONFIG
    assert readout.notices == [] and not readout.needs_rewrite and not readout.damaged


def test_a_torn_last_line_is_cut_off_and_the_next_append_is_clean(log):
    whole = log.path.read_bytes()
    log.path.write_bytes(whole + lines(log)[-1][:37])  # killed in the middle of writing record 6
    readout = log.inspect()
    assert [r.index for r in readout.records] == list(range(6))
    assert readout.torn_bytes == 37 and "cut off by an interrupted write" in readout.notices[0]
    assert log.path.read_bytes() == whole  # truncated in place
    log.append(record(6))
    assert [r.index for r in EvaluationLog(log.path).read()] == list(range(7))


def test_an_exact_duplicate_of_the_last_line_is_dropped(log):
    content = lines(log)
    write_lines(log, content + [content[-1]])
    readout = log.inspect()
    assert [r.index for r in readout.records] == list(range(6))
    assert readout.needs_rewrite and not readout.damaged
    assert readout.notices == ["evaluations.jsonl line 8: a repeat of line 7; dropped."]


def test_inserted_garbage_mid_file_is_named_and_later_records_are_kept(log):
    content = lines(log)
    write_lines(log, content[:3] + [b"\x00\x00garbage{{"] + content[3:])
    readout = log.inspect()
    assert [r.index for r in readout.records] == list(range(6))  # nothing after it was dropped
    assert readout.damaged
    assert readout.notices[0].startswith("evaluations.jsonl line 4: not a log record")


def test_a_record_overwritten_by_garbage_stops_trust_at_that_line(log):
    content = lines(log)
    content[3] = b'{"half a record": '
    write_lines(log, content)
    readout = log.inspect()
    assert [r.index for r in readout.records] == [0, 1]  # records 3.. cannot be verified without #2
    assert "line 4: not a log record" in readout.notices[0]
    assert all("checksum mismatch" in n for n in readout.notices[1:4])
    assert "2 verified record(s) kept" in readout.notices[-1]


def test_an_edited_objective_is_detected(log):
    content = lines(log)
    line = json.loads(content[-1])
    line["record"]["objective"] = 1e-9
    content[-1] = json.dumps(line).encode()
    write_lines(log, content)
    readout = log.inspect()
    assert [r.index for r in readout.records] == list(range(5))
    assert "line 7: checksum mismatch for evaluation #5 (the record was edited" in readout.notices[0]


def test_a_log_of_another_configuration_or_format_is_not_trusted(log, tmp_path):
    assert log.inspect().configuration_sha256 == CONFIG
    old = tmp_path / "old.jsonl"
    old.write_text(record(0).model_dump_json() + "\n")  # the unchained format of autoctl <= 0.1
    readout = EvaluationLog(old).inspect()
    assert readout.records == [] and readout.damaged and "line 1: not an autoctl.evaluations/2 header" in readout.notices[0]


def test_rewriting_keeps_the_damaged_file_beside_the_log(log):
    content = lines(log)
    write_lines(log, content + [b"junk"])
    readout = log.inspect()
    kept = log.start(CONFIG, readout.records, keep_damaged=True)
    assert kept is not None and kept.read_bytes().endswith(b"junk\n")
    assert log.inspect().notices == []
