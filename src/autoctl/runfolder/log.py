"""The evaluation log ``evaluations.jsonl``: append-only, one checksummed record per line.

Format (``autoctl.evaluations/2``)::

    {"schema": "autoctl.evaluations/2", "configuration_sha256": "<run.json's hash>"}
    {"record": {"index": 0, ...}, "chain": "<sha256(header chain + record)>"}
    {"record": {"index": 1, ...}, "chain": "<sha256(chain of line 2 + record)>"}

Each record's ``chain`` hashes the previous line's chain together with the record itself, and the
first chain starts from the header, which names the run's configuration. So a record that was
edited (a J typed in), removed, reordered or copied from another run no longer verifies, and
neither does anything after it.

Reading is strict (:meth:`EvaluationLog.inspect`):

* a *torn* last line (no final newline: the writer was killed mid-write) is cut off the file, and
  said so;
* an exact copy of the line before it (a write repeated by a crash between write and
  bookkeeping) is dropped, and said so;
* any other line that is not a verified record (garbage, an edit, a gap) is named by its line
  number. Lines after it that still continue the chain are kept (garbage *inserted* between two
  records loses nothing); records that can no longer be verified are not trusted and will be
  evaluated again. The file as found is kept beside the log (``evaluations.jsonl.damaged-<UTC>``)
  before the verified records are rewritten, so nothing is silently lost.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..evidence.atomic import atomic_write_text

LOG_SCHEMA = "autoctl.evaluations/2"


def _chain(previous: str, payload: str) -> str:
    return hashlib.sha256(f"{previous}\n{payload}".encode()).hexdigest()


def _header(configuration_sha256: str) -> str:
    return json.dumps({"schema": LOG_SCHEMA, "configuration_sha256": configuration_sha256})


@dataclass
class LogReadout:
    """What :meth:`EvaluationLog.inspect` found.

    Attributes:
        records: the verified records, index 0, 1, 2, ... without gaps.
        configuration_sha256: the configuration the header names (``None`` without a valid header).
        notices: one sentence per thing that was repaired or not trusted, naming the line (1-based).
        needs_rewrite: the file holds more than ``records`` (duplicates, damage) and must be rewritten.
        damaged: some line was neither a record nor a harmless duplicate or torn tail.
        torn_bytes: bytes of a torn last line that were cut off (0 if none).
    """

    records: list[Any] = field(default_factory=list)
    configuration_sha256: str | None = None
    notices: list[str] = field(default_factory=list)
    needs_rewrite: bool = False
    damaged: bool = False
    torn_bytes: int = 0


class EvaluationLog:
    """``evaluations.jsonl`` of one run; see the module docstring for the format and the checks.

    Args:
        path: the log file.
        record_type: the pydantic model of one record (default: the evidence ``EvaluationRecord``).
    """

    def __init__(self, path: str | Path, record_type: type | None = None) -> None:
        if record_type is None:
            from ..evidence.record import EvaluationRecord as record_type
        self.path = Path(path)
        self.record_type = record_type
        self._tail: str | None = None  # chain of the last line on disk, once known

    # -- reading ----------------------------------------------------------------------------------

    def inspect(self, *, cut_torn_tail: bool = True) -> LogReadout:
        """Read and verify the log; a torn last line is cut off the file (unless told not to)."""
        out = LogReadout()
        try:
            data = self.path.read_bytes()
        except FileNotFoundError:
            return out
        if data and not data.endswith(b"\n"):
            keep = data.rfind(b"\n") + 1
            out.torn_bytes = len(data) - keep
            out.notices.append(f"{self.path.name}: the last line ({out.torn_bytes} bytes) was cut off by an "
                               "interrupted write; it was removed.")
            data = data[:keep]
            if cut_torn_tail:
                os.truncate(self.path, keep)
        lines = data.split(b"\n")[:-1]
        if not lines:
            return out
        try:
            header = json.loads(lines[0])
            if header.get("schema") != LOG_SCHEMA or not isinstance(header.get("configuration_sha256"), str):
                raise ValueError
        except ValueError:
            out.damaged = out.needs_rewrite = True
            out.notices.append(f"{self.path.name} line 1: not an {LOG_SCHEMA} header (an older or foreign log); "
                               f"none of its {len(lines) - 1} records can be verified.")
            return out
        out.configuration_sha256 = header["configuration_sha256"]
        previous = _chain("", lines[0].decode())
        last_good: bytes | None = None
        for number, raw in enumerate(lines[1:], start=2):
            if raw == last_good:
                out.needs_rewrite = True
                out.notices.append(f"{self.path.name} line {number}: a repeat of line {number - 1}; dropped.")
                continue
            record, chain, problem = self._verify(raw, previous, expected_index=len(out.records))
            if problem is None:
                out.records.append(record)
                previous, last_good = chain, raw
                continue
            out.damaged = out.needs_rewrite = True
            last_good = None
            out.notices.append(f"{self.path.name} line {number}: {problem}; not trusted.")
        if out.damaged:
            dropped = len(lines) - 1 - len(out.records)
            out.notices.append(f"{self.path.name}: {len(out.records)} verified record(s) kept, {dropped} line(s) "
                               "not used; evaluations from there on are run again.")
        self._tail = previous
        return out

    def _verify(self, raw: bytes, previous: str, *, expected_index: int):
        try:
            line = json.loads(raw)
            payload_obj, chain = line["record"], line["chain"]
        except (ValueError, KeyError, TypeError):
            return None, None, "not a log record (garbage or a partial write)"
        try:
            record = self.record_type.model_validate(payload_obj)
        except ValueError as exc:
            first = str(exc).splitlines()[1:2]
            return None, None, f"a record that does not fit the schema ({first[0].strip() if first else exc})"
        payload = record.model_dump_json()
        expected = _chain(previous, payload)
        if chain != expected:
            return None, None, (f"checksum mismatch for evaluation #{getattr(record, 'index', '?')} "
                                "(the record was edited, or a line before it is missing or out of order)")
        if getattr(record, "index", expected_index) != expected_index:
            return None, None, f"evaluation index {record.index} where {expected_index} was due"
        return record, expected, None

    def read(self) -> list[Any]:
        """The verified records (does not modify the file)."""
        return self.inspect(cut_torn_tail=False).records

    # -- writing ----------------------------------------------------------------------------------

    def start(self, configuration_sha256: str, records: list[Any] = (), *, keep_damaged: bool = False) -> Path | None:
        """Rewrite the log as header + ``records``, atomically; returns where the old file was kept.

        Args:
            keep_damaged: copy the file as found to ``<name>.damaged-<UTC>`` first.
        """
        kept = None
        if keep_damaged and self.path.is_file():
            stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%SZ")
            kept = self.path.with_name(f"{self.path.name}.damaged-{stamp}")
            shutil.copyfile(self.path, kept)
        header = _header(configuration_sha256)
        previous = _chain("", header)
        lines = [header]
        for record in records:
            payload = record.model_dump_json()
            previous = _chain(previous, payload)
            lines.append(self._line(payload, previous))
        atomic_write_text(self.path, "\n".join(lines) + "\n")
        self._tail = previous
        return kept

    @staticmethod
    def _line(payload: str, chain: str) -> str:
        return f'{{"record": {payload}, "chain": "{chain}"}}'

    def append(self, record: Any) -> None:
        """Append one record and flush it to disk (one ``write`` call, then ``fsync``)."""
        if self._tail is None:
            self.inspect()
            if self._tail is None:
                raise RuntimeError(f"{self.path}: start() the log before appending to it")
        payload = record.model_dump_json()
        chain = _chain(self._tail, payload)
        data = (self._line(payload, chain) + "\n").encode()
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, data)
            os.fsync(fd)
        finally:
            os.close(fd)
        self._tail = chain
