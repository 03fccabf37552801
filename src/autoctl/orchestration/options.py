"""Up-front checks of every ``design()`` option: type, range, callables, before any work starts.

A bad option is refused at once with a :class:`UserInputError` naming it (``design(progress=...)``),
instead of failing deep inside a stage after minutes of work.
"""

from __future__ import annotations

import math
from pathlib import Path

from ..errors import UserInputError

DESIGN_OPTIONS = (
    "out_dir", "preset", "seed", "budget", "n_mesh", "q", "anti_windup", "jit", "cache_dir", "strategies",
    "backend_options", "dt_control_s", "rk4_substeps", "kp_factors", "ki_factors", "tuning_options",
    "resume", "progress", "sandbox_timeout_s", "solve_steady_state", "max_horizon", "probe_horizon",
    "settling_band",
)


def _field(name: str) -> str:
    return f"design({name}=...)"


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _positive(name, v, what="a positive number"):
    if not (_is_number(v) and v > 0):
        raise UserInputError(_field(name), f"must be {what}, got {v!r}.")


def _factor_pair(name, v):
    ok = isinstance(v, (tuple, list)) and len(v) == 2 and all(_is_number(x) and x > 0 for x in v)
    if not ok or not v[0] < v[1]:
        raise UserInputError(_field(name), f"must be a pair (low, high) of positive factors with low < high, got {v!r}.",
                             "e.g. (0.5, 1.5).")


def check_design_options(options: dict) -> None:
    """Raise :class:`UserInputError` for the first unknown or malformed option (see module doc)."""
    from ..strategies import default_strategies
    from ..strategies.base import PRESETS, merge_strategies

    unknown = sorted(set(options) - set(DESIGN_OPTIONS))
    if unknown:
        raise UserInputError(_field(unknown[0]), f"unknown option(s) {unknown}.",
                             f"valid options: {', '.join(DESIGN_OPTIONS)}.")
    o = {k: v for k, v in options.items() if v is not None}
    if "out_dir" in o and not isinstance(o["out_dir"], (str, Path)):
        raise UserInputError(_field("out_dir"), f"must be a path, got {type(o['out_dir']).__name__}.")
    if "preset" in o and o["preset"] not in PRESETS:
        raise UserInputError(_field("preset"), f"unknown preset {o['preset']!r}.", f"use one of {list(PRESETS)}.")
    if "seed" in o and not (_is_int(o["seed"]) and o["seed"] >= 0):
        raise UserInputError("seed", f"must be a non-negative integer, got {o['seed']!r}.")
    if "budget" in o and not (_is_int(o["budget"]) and o["budget"] >= 2):
        raise UserInputError("budget", f"must be an integer number of evaluations, got {o['budget']!r}.")
    if "n_mesh" in o and not (_is_int(o["n_mesh"]) and o["n_mesh"] >= 0):
        raise UserInputError(_field("n_mesh"), f"must be a non-negative integer, got {o['n_mesh']!r}.")
    if "q" in o and not (_is_int(o["q"]) and o["q"] >= 1):
        raise UserInputError(_field("q"), f"must be an integer >= 1, got {o['q']!r}.")
    if "anti_windup" in o and o["anti_windup"] not in ("none", "clamping", "back_calculation"):
        raise UserInputError("anti_windup", f"unknown scheme {o['anti_windup']!r}.",
                             "use 'none', 'clamping' or 'back_calculation'.")
    for name in ("jit", "resume", "solve_steady_state"):
        if name in o and not isinstance(o[name], bool):
            raise UserInputError(_field(name), f"must be True or False, got {o[name]!r}.")
    if "cache_dir" in o and not (o["cache_dir"] is False or isinstance(o["cache_dir"], (str, Path))):
        raise UserInputError(_field("cache_dir"), f"must be a path or False, got {o['cache_dir']!r}.")
    if "strategies" in o:
        if isinstance(o["strategies"], dict):
            for k, fn in o["strategies"].items():
                if not callable(fn):
                    raise UserInputError(f"strategies[{k!r}]", "must be a callable strategy function.")
        merge_strategies(default_strategies(), o["strategies"])  # names and types, as the pipeline will
    for name in ("backend_options", "tuning_options"):
        if name in o and not isinstance(o[name], dict):
            raise UserInputError(_field(name), f"must be a dict of keyword options, got {type(o[name]).__name__}.")
    if "progress" in o and not callable(o["progress"]):
        raise UserInputError(_field("progress"), f"must be a callable f(record, total) or None, got {o['progress']!r}.",
                             "pass None for no progress reporting.")
    for name in ("dt_control_s", "max_horizon", "probe_horizon", "sandbox_timeout_s"):
        if name in o:
            _positive(name, o[name])
    if "rk4_substeps" in o and not (_is_int(o["rk4_substeps"]) and o["rk4_substeps"] >= 1):
        raise UserInputError(_field("rk4_substeps"), f"must be an integer >= 1, got {o['rk4_substeps']!r}.")
    if "settling_band" in o and not (_is_number(o["settling_band"]) and 0 < o["settling_band"] < 1):
        raise UserInputError(_field("settling_band"), f"must be a fraction of the step in (0, 1), got {o['settling_band']!r}.")
    for name in ("kp_factors", "ki_factors"):
        if name in o:
            _factor_pair(name, o[name])
