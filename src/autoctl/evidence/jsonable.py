"""NumPy values to plain Python data, for strategies (plain lists and floats) and for JSON records."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def plain(value: Any, *, json_safe: bool = False) -> Any:
    """A copy of ``value`` with NumPy arrays and scalars turned into lists and Python numbers.

    Dicts, lists and tuples are copied recursively (tuples become lists). With ``json_safe``, the
    result is also valid strict JSON: non-finite floats become ``None``, dict keys strings, and any
    other object its ``str``; without it, NaN stays NaN and other objects pass through unchanged.
    """
    if isinstance(value, dict):
        return {(str(k) if json_safe else k): plain(v, json_safe=json_safe) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v, json_safe=json_safe) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist(), json_safe=json_safe) if json_safe else value.tolist()
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if not json_safe or math.isfinite(v) else None
    if isinstance(value, (np.integer, np.bool_)):
        return value.item()
    if not json_safe or isinstance(value, (str, int, bool)) or value is None:
        return value
    return str(value)


def jsonable(value: Any) -> Any:
    """JSON-safe copy: NaN/inf become None, NumPy scalars plain numbers, tuples lists."""
    return plain(value, json_safe=True)
