"""The artifact cache: validated modules keyed by everything that determined them.

Key = sha256 of (task name, prompt hash, backend name (provider and model), upstream artifact
hashes, plant hash). A hit replays the validated module without calling the backend, so an
LLM-driven design is reproducible; the replayed module is still re-validated by the pipeline.
Entries are JSON files written atomically.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from ..evidence.atomic import atomic_write_text


def cache_key(
    *, task: str, prompt_hash: str, backend: str, upstream_hashes: dict[str, str], plant_hash: str, context_hash: str = ""
) -> str:
    material = json.dumps(
        {"task": task, "prompt": prompt_hash, "backend": backend, "upstream": upstream_hashes, "plant": plant_hash,
         "context": context_hash},
        sort_keys=True,
    )
    return hashlib.sha256(material.encode()).hexdigest()


class ArtifactCache:
    """A folder of cached artifacts (``<key>.json`` with the module source and its metadata)."""

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)

    def get(self, key: str) -> dict | None:
        path = self.directory / f"{key}.json"
        if not path.is_file():
            return None
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError):
            return None  # a damaged entry is a miss, never an error

    def put(self, key: str, entry: dict) -> Path:
        path = self.directory / f"{key}.json"
        atomic_write_text(path, json.dumps(entry, indent=1, sort_keys=True))
        return path
