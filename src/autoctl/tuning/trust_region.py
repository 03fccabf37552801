"""Tuning past the local box: move the box when the best point sits on one of its faces.

The paper's local box (``Kp x [0.5, 1.5]``, ``Ki x [0.25, 4]``) is a guess around the initial
gains. When the best gains found so far lie on a face, the optimum is probably outside, and a
fixed box can only report that. A trust-region loop in the spirit of TuRBO (Eriksson et al.,
2019) re-centres the box on the incumbent instead, inside the same evaluation budget:

* every ``check_every`` BO evaluations, each dimension whose best value lies within
  ``face_tolerance`` (unit-cube distance) of a face is re-centred on the best value and its width
  multiplied by ``expansion``: with the default 2 the new interval reaches as far past the face as
  the old box reached inside it;
* interior dimensions keep their interval, so a box whose best point is interior is unchanged;
* widths are measured in the search coordinates, so log-scaled gains stay log-scaled and grow
  by ratios (``Ki x [0.25, 4]`` with its best value on the upper face becomes ``x [0.25, 64]``
  of the initial value, not an additive step);
* the new box is clipped to the controller's global admissible range; a dimension whose best
  value is on a global bound stays there (it is reported, nothing else can move it);
* at most ``max_moves`` moves per run; the step is a pure function of (box, best point, bounds,
  config), so a run stays deterministic and resumable.

Unlike TuRBO, the box never shrinks: shrinking is what the GP's length scales already do inside a
box, and with ~40 evaluations there is no budget for restarts.

Example:
    >>> from autoctl.tuning.box import ParameterBox
    >>> box = ParameterBox(("Kp", "Ki"), (0.5, 2.5e-4), (1.5, 4e-3), (1.0, 1e-3), (False, True))
    >>> step = trust_region_step(box, (1.5, 1e-3), global_lower=(0, 0), global_upper=(10, 1))
    >>> step.moved, step.box.lower, step.box.upper
    ((True, False), (0.5, 0.00025), (2.5, 0.004))
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ..errors import UserInputError
from .box import ParameterBox

__all__ = ["BoxMove", "TrustRegionConfig", "TrustRegionStep", "face_positions", "trust_region_step"]

Face = Literal["lower", "upper"] | None


@dataclass(frozen=True)
class TrustRegionConfig:
    """Settings of the trust-region box moves (see the module docstring).

    Attributes:
        check_every: BO evaluations between two checks of the incumbent's position (>= 1).
        expansion: width factor of a re-centred dimension, in search coordinates (>= 1; 1 only
            re-centres).
        face_tolerance: unit-cube distance from a face within which a value counts as on it,
            in [0, 0.5).
        max_moves: most box moves in one run (>= 0; 0 disables the trust region).
    """

    check_every: int = 8
    expansion: float = 2.0
    face_tolerance: float = 0.02
    max_moves: int = 4

    def __post_init__(self) -> None:
        for name, low in (("check_every", 1), ("max_moves", 0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
                raise UserInputError(f"TrustRegionConfig.{name}", f"must be an integer >= {low}, got {value!r}.")
        e = self.expansion
        if isinstance(e, bool) or not isinstance(e, (int, float)) or not math.isfinite(e) or e < 1.0:
            raise UserInputError("TrustRegionConfig.expansion", f"must be a finite number >= 1, got {e!r}.")
        t = self.face_tolerance
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0.0 <= t < 0.5:
            raise UserInputError("TrustRegionConfig.face_tolerance", f"must be a number in [0, 0.5), got {t!r}.")


@dataclass(frozen=True)
class TrustRegionStep:
    """The outcome of one :func:`trust_region_step`.

    Attributes:
        box: the new box (the old one, unchanged, when nothing moved).
        faces: per dimension, the face of the *old* box the best value was on (None: interior).
        moved: per dimension, whether its interval changed.
        at_global_bound: per dimension, whether the best value is on the global admissible range's
            bound on its face side, so the box cannot grow that way.
    """

    box: ParameterBox
    faces: tuple[Face, ...]
    moved: tuple[bool, ...]
    at_global_bound: tuple[bool, ...]

    @property
    def any_moved(self) -> bool:
        return any(self.moved)


@dataclass(frozen=True)
class BoxMove:
    """One box of a run's history: in use from evaluation ``start_index`` on.

    ``faces`` and ``moved`` describe the step that produced it (all None/False for the first box).
    """

    start_index: int
    box: ParameterBox
    faces: tuple[Face, ...]
    moved: tuple[bool, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"start_index": self.start_index, "lower": list(self.box.lower), "upper": list(self.box.upper),
                "log_scale": list(self.box.log_scale), "faces": list(self.faces), "moved": list(self.moved)}


def face_positions(box: ParameterBox, theta: Sequence[float], tolerance: float = 0.02) -> tuple[Face, ...]:
    """Per dimension, ``"lower"``/``"upper"`` if ``theta`` lies within ``tolerance`` of that face
    (unit-cube distance, so log-scaled dimensions are judged on their log scale), else None."""
    z = box.to_unit(np.asarray(theta, float).reshape(-1))
    return tuple("lower" if zi <= tolerance else "upper" if zi >= 1.0 - tolerance else None for zi in z)


def _to_search(value: np.ndarray, log: np.ndarray) -> np.ndarray:
    return np.where(log, np.log(np.where(log, value, 1.0)), value)


def trust_region_step(
    box: ParameterBox,
    best_theta: Sequence[float],
    global_lower: Sequence[float],
    global_upper: Sequence[float],
    config: TrustRegionConfig = TrustRegionConfig(),
) -> TrustRegionStep:
    """Re-centre and widen every dimension of ``box`` whose best value lies on a face.

    Args:
        box: the current box.
        best_theta: the incumbent, physical units, inside ``box``.
        global_lower, global_upper: the controller's admissible range; the new box stays inside.
        config: expansion factor and face tolerance.

    Returns:
        a :class:`TrustRegionStep`; its box has the same names and log scales, and ``best_theta``
        as its initial point.
    """
    best = np.asarray(best_theta, float).reshape(-1)
    lo_g, hi_g = np.asarray(global_lower, float).reshape(-1), np.asarray(global_upper, float).reshape(-1)
    for field, arr in (("best_theta", best), ("global_lower", lo_g), ("global_upper", hi_g)):
        if arr.shape != (box.dim,):
            raise UserInputError(field, f"has {arr.size} entries, the box has {box.dim}.")
    if np.any(best < np.asarray(box.lower)) or np.any(best > np.asarray(box.upper)):
        raise UserInputError("best_theta", f"{best.tolist()} lies outside the box [{box.lower}, {box.upper}].")
    faces = face_positions(box, best, config.face_tolerance)
    log = np.array(box.log_scale)
    lo_t, hi_t, best_t = (_to_search(np.asarray(v, float), log) for v in (box.lower, box.upper, best))
    lower, upper = list(box.lower), list(box.upper)
    moved, at_global = [False] * box.dim, [False] * box.dim
    for i, face in enumerate(faces):
        if face is None:
            continue
        at_global[i] = bool(best[i] <= lo_g[i]) if face == "lower" else bool(best[i] >= hi_g[i])
        half = 0.5 * config.expansion * (hi_t[i] - lo_t[i])
        new = np.array([best_t[i] - half, best_t[i] + half])
        if log[i]:
            new = np.exp(new)
        # The global range bounds the box; a log-scaled dimension also keeps a positive lower bound.
        new_lo, new_hi = max(float(new[0]), lo_g[i]), min(float(new[1]), hi_g[i])
        if log[i] and new_lo <= 0.0:
            new_lo = float(box.lower[i])
        new_lo, new_hi = min(new_lo, best[i]), max(new_hi, best[i])
        if new_lo < new_hi and (new_lo, new_hi) != (lower[i], upper[i]):
            lower[i], upper[i], moved[i] = new_lo, new_hi, True
    new_box = box if not any(moved) else ParameterBox(box.names, tuple(lower), tuple(upper), tuple(best), box.log_scale)
    return TrustRegionStep(box=new_box, faces=faces, moved=tuple(moved), at_global_bound=tuple(at_global))
