"""Drawn variants of the plantwide classes (issue 20): each class's textbook plant (``examples/plantwide``)
with its physical constants drawn around the book's values, written as a model file of its own.

A variant changes the constants a model file assigns at its top (``NAME = number``, or the reactors'
nominal-input tuple), before the file computes its own nominal steady state from them, so every variant
is a consistent plant at a steady state, inside its metadata's bounds. The draws are factors in
``[1 / SPREAD, SPREAD]`` (log-uniform; coolant temperatures are shifted by up to ``COOLANT_SHIFT_K``
instead), seeded, so a suite is the same for the same seed.

    >>> from plantwide_variants import CLASSES, write_variants
    >>> paths = write_variants(Path("/tmp/variants"), n_per_class=20, seed=0)   # [(class, path), ...]
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PLANTWIDE = ROOT / "examples" / "plantwide"
#: Each constant is multiplied by a factor in [1 / SPREAD, SPREAD] (log-uniform).
SPREAD = 1.18
#: The reactors' coolant temperature is shifted by up to this many kelvin either way.
COOLANT_SHIFT_K = 5.0

#: class -> (model file, the scalar constants drawn). The reactors' nominal inputs (q, C_Af, T_f, T_c) are
#: drawn by ``_reactor_inputs``: the feed flow by a factor, the coolant temperature by a shift.
CLASSES: dict[str, tuple[str, tuple[str, ...]]] = {
    "conserved_total": ("conserved_tanks_model.py", ("K", "U_NOM", "H1_NOM")),
    "double_integrator": ("surge_tank_rate_model.py", ("AREA", "C_VALVE", "Q_IN_NOM", "H_NOM")),
    "spare_mvs": ("reactor_four_inputs_model.py", ()),
    "monitored_cv": ("reactor_monitored_model.py", ()),
    "near_yield_maximum": ("van_de_vusse_model.py", ("D_NOM",)),
    "ph_buffer": ("ph_buffer_model.py", ("S0", "W0", "C_B0", "F_A_NOM")),
}
_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"


def _factor(rng: np.random.Generator) -> float:
    return float(np.exp(rng.uniform(-np.log(SPREAD), np.log(SPREAD))))


def _scaled(text: str, name: str, factor: float) -> str:
    """``text`` with the first top-level ``NAME = number`` multiplied by ``factor``."""
    pattern = re.compile(rf"^({re.escape(name)}\s*=\s*)({_NUMBER})", re.MULTILINE)
    match = pattern.search(text)
    if match is None:
        raise ValueError(f"no top-level assignment 'NAME = number' for {name}")
    return text[:match.start(2)] + repr(float(match.group(2)) * factor) + text[match.end(2):]


def _reactor_inputs(text: str, rng: np.random.Generator) -> tuple[str, dict]:
    pattern = re.compile(r"^(U_NOM\s*=\s*\()([^)]*)(\))", re.MULTILINE)
    match = pattern.search(text)
    if match is None:
        raise ValueError("no top-level U_NOM tuple")
    q, caf, tf, tc = (float(v) for v in match.group(2).split(","))
    q, tc = q * _factor(rng), tc + rng.uniform(-COOLANT_SHIFT_K, COOLANT_SHIFT_K)
    values = ", ".join(repr(v) for v in (q, caf, tf, tc))
    return text[:match.start(2)] + values + text[match.end(2):], {"q": q, "T_c": tc}


def variant_text(cls: str, rng: np.random.Generator) -> tuple[str, dict]:
    """The model text of one drawn variant of ``cls`` and the values drawn."""
    filename, names = CLASSES[cls]
    text = (PLANTWIDE / filename).read_text()
    drawn = {}
    if not names:
        text, drawn = _reactor_inputs(text, rng)
    for name in names:
        factor = _factor(rng)
        text = _scaled(text, name, factor)
        drawn[name] = factor
    return text, drawn


#: Draws tried per variant before a class is given up: a draw whose model file cannot compute its own
#: nominal steady state (its solver's start far from the new point) is no plant, and is drawn again.
MAX_DRAWS = 10


def write_variants(out: Path, *, n_per_class: int, seed: int = 0, classes=None) -> list[tuple[str, Path, dict]]:
    """``n_per_class`` variants of each class (``classes``: a subset) as model files under ``out``:
    ``[(class, path, drawn), ...]``, drawn from ``numpy.random.default_rng([seed, class index])``; each
    file loads as a plant at its steady state (``drawn["redrawn"]``: the draws refused before it)."""
    from autoctl import load_plant
    from autoctl.errors import PlantContractError

    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for cls in classes or CLASSES:
        rng = np.random.default_rng([seed, list(CLASSES).index(cls)])
        for k in range(n_per_class):
            path = out / f"{cls}_{k:02d}_model.py"
            for attempt in range(MAX_DRAWS):
                text, drawn = variant_text(cls, rng)
                path.write_text(text)
                try:
                    load_plant(path)
                    break
                except PlantContractError:
                    continue
            else:
                raise RuntimeError(f"{cls}: no drawn variant in {MAX_DRAWS} draws is a plant at a steady state")
            rows.append((cls, path, {**drawn, "redrawn": attempt}))
    return rows
