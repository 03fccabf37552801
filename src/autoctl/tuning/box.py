"""The search box a tuner works in, and the map between physical units and the unit cube.

A tuner never sees a plant or a controller: it sees an objective ``J(theta)`` and a
:class:`ParameterBox`. Everything the optimizer does happens in the unit cube ``[0, 1]^d``;
:meth:`ParameterBox.from_unit` turns a unit-cube point back into controller parameters in their
physical units (e.g. ``Kp`` in MV units per CV unit, ``Ki`` in MV units per CV unit per second).

Integral gains span orders of magnitude inside the paper's ``[0.25, 4] x`` range, so dimensions
flagged ``log_scale`` are mapped logarithmically: equal steps in ``z`` are equal *ratios* of the
gain, which is how a control engineer thinks about them and what keeps a GP's length scale
meaningful across the box.

Example:
    >>> box = local_box(initial=(1.0, 0.001), kinds=("kp", "ki"),
    ...                 global_lower=(0.0, 0.0), global_upper=(10.0, 1.0), names=("Kp", "Ki"))
    >>> box.lower, box.upper
    ((0.5, 0.00025), (1.5, 0.004))
    >>> box.to_unit(box.initial).round(6).tolist()
    [0.5, 0.5]
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import UserInputError

__all__ = ["ParameterBox", "local_box"]

#: A local box whose upper/lower ratio reaches this is searched on a log scale.
LOG_SCALE_RATIO = 10.0


def _as_float_tuple(field: str, values: Sequence[float]) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError) as exc:
        raise UserInputError(field, f"must be a sequence of numbers, got {values!r}.") from exc
    for i, v in enumerate(out):
        if not math.isfinite(v):
            raise UserInputError(f"{field}[{i}]", f"must be finite, got {v}.")
    return out


@dataclass(frozen=True)
class ParameterBox:
    """An axis-aligned box of controller parameters, in physical units.

    Args:
        names: one name per parameter, e.g. ``("loop1.Kp", "loop1.Ki", ...)``.
        lower: lower bounds, length ``d``, physical units.
        upper: upper bounds, length ``d``, each strictly above its lower bound.
        initial: the starting parameters (the controller's declared initial values), inside the box.
        log_scale: per dimension, whether the unit-cube map is logarithmic; a log-scaled
            dimension must have a strictly positive lower bound.

    Sequences are stored as tuples, so a box is hashable and safe to share.
    """

    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    initial: tuple[float, ...]
    log_scale: tuple[bool, ...]

    def __post_init__(self) -> None:
        if isinstance(self.names, str):
            raise UserInputError("names", "must be a sequence of names, not a single string.")
        names = tuple(str(n) for n in self.names)
        lower = _as_float_tuple("lower", self.lower)
        upper = _as_float_tuple("upper", self.upper)
        initial = _as_float_tuple("initial", self.initial)
        log_scale = tuple(bool(f) for f in self.log_scale)
        d = len(names)
        if d == 0:
            raise UserInputError("names", "a box needs at least one parameter.")
        if len(set(names)) != d:
            raise UserInputError("names", f"names must be unique, got {names}.")
        for field, seq in (("lower", lower), ("upper", upper), ("initial", initial),
                           ("log_scale", log_scale)):
            if len(seq) != d:
                raise UserInputError(field, f"has length {len(seq)}, expected {d} (one per name).")
        for i in range(d):
            if not lower[i] < upper[i]:
                raise UserInputError(
                    f"upper[{i}]",
                    f"{names[i]}: upper bound {upper[i]} must be strictly above lower {lower[i]}.",
                    "widen the box or drop the parameter from tuning.",
                )
            if not lower[i] <= initial[i] <= upper[i]:
                raise UserInputError(
                    f"initial[{i}]",
                    f"{names[i]}: initial value {initial[i]} lies outside [{lower[i]}, {upper[i]}].",
                    "choose bounds that contain the initial parameters.",
                )
            if log_scale[i] and lower[i] <= 0.0:
                raise UserInputError(
                    f"log_scale[{i}]",
                    f"{names[i]}: a log-scaled dimension needs a positive lower bound, got {lower[i]}.",
                    "use a linear scale or a positive lower bound.",
                )
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        object.__setattr__(self, "initial", initial)
        object.__setattr__(self, "log_scale", log_scale)

    @property
    def dim(self) -> int:
        """Number of parameters ``d``."""
        return len(self.names)

    @property
    def bounds(self) -> np.ndarray:
        """``2 x d`` array ``[lower; upper]`` in physical units."""
        return np.array([self.lower, self.upper], dtype=float)

    def _check_shape(self, field: str, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.ndim not in (1, 2) or x.shape[-1] != self.dim:
            raise UserInputError(field, f"expected shape (d,) or (n, d) with d={self.dim}, got {x.shape}.")
        return x

    def _unit_edges(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        log = np.array(self.log_scale)
        lo = np.where(log, np.log(np.where(log, self.lower, 1.0)), self.lower)
        hi = np.where(log, np.log(np.where(log, self.upper, 1.0)), self.upper)
        return log, lo, hi

    def to_unit(self, theta: np.ndarray) -> np.ndarray:
        """Map physical parameters ``theta`` (``d`` or ``n x d``) to the unit cube (same shape).

        Points outside the box map outside ``[0, 1]``; nothing is clipped here.
        """
        theta = self._check_shape("theta", theta)
        log, lo, hi = self._unit_edges()
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(log, np.log(np.where(log, theta, 1.0)), theta)
        z = (t - lo) / (hi - lo)
        # Bounds land exactly on 0 and 1 so that the round trip is exact at the box faces.
        z = np.where(theta == np.asarray(self.lower), 0.0, z)
        return np.where(theta == np.asarray(self.upper), 1.0, z)

    def from_unit(self, z: np.ndarray) -> np.ndarray:
        """Map unit-cube points ``z`` (``d`` or ``n x d``) to physical parameters (same shape).

        ``z = 0`` and ``z = 1`` give the bounds exactly (no ``exp(log(x))`` rounding), so the
        single-parameter seed points sit on the box faces bit for bit.
        """
        z = self._check_shape("z", z)
        log, lo, hi = self._unit_edges()
        t = lo + z * (hi - lo)
        theta = np.where(log, np.exp(np.where(log, t, 0.0)), t)
        # exp(log(lower)) can land an ulp outside the box; a point of the cube must not.
        inside = (z >= 0.0) & (z <= 1.0)
        theta = np.where(inside, np.clip(theta, self.lower, self.upper), theta)
        theta = np.where(z == 0.0, np.asarray(self.lower), theta)
        return np.where(z == 1.0, np.asarray(self.upper), theta)

    def clip(self, theta: np.ndarray) -> np.ndarray:
        """Clip physical parameters ``theta`` (``d`` or ``n x d``) into the box."""
        theta = self._check_shape("theta", theta)
        return np.clip(theta, self.lower, self.upper)


#: The paper's local box: Kp within [0.5, 1.5] and Ki within [0.25, 4] times its initial value.
PAPER_KP_FACTORS: tuple[float, float] = (0.5, 1.5)
PAPER_KI_FACTORS: tuple[float, float] = (0.25, 4.0)


def local_box(
    initial: Sequence[float],
    kinds: Sequence[str],
    global_lower: Sequence[float],
    global_upper: Sequence[float],
    names: Sequence[str],
    kp_factors: tuple[float, float] = PAPER_KP_FACTORS,
    ki_factors: tuple[float, float] = PAPER_KI_FACTORS,
    *,
    other_factors: Mapping[str, tuple[float, float]] | None = None,
) -> ParameterBox:
    """The paper's local tuning box around the initial parameters, clipped to global bounds.

    Each parameter's local range is ``[f_lo, f_hi] x`` its initial value (``kp_factors`` for
    ``kind == "kp"``, ``ki_factors`` for ``"ki"``, ``other_factors[kind]`` otherwise), then
    intersected with the controller's global admissible range ``[global_lower, global_upper]``.
    Integral and derivative gains, and any positive dimension whose upper/lower ratio is at least 10,
    are searched on a log scale.

    Args:
        initial: the controller's initial parameters, length ``d``, physical units.
        kinds: the kind of each parameter, e.g. ``("kp", "ki", "kp", "ki")``.
        global_lower, global_upper: the controller's global bounds, length ``d``.
        names: parameter names, length ``d``.
        kp_factors, ki_factors: ``(f_lo, f_hi)`` with ``0 < f_lo <= 1 <= f_hi`` and ``f_lo < f_hi``.
        other_factors: factor ranges for any other kinds, keyed by kind.

    A negative initial value (a reverse-acting loop) gets the same factor range, so its interval
    is ``[f_hi * v, f_lo * v]``. A zero initial value has no multiplicative neighbourhood and is
    rejected.
    """
    initial_t = _as_float_tuple("initial", initial)
    lower_g = _as_float_tuple("global_lower", global_lower)
    upper_g = _as_float_tuple("global_upper", global_upper)
    if isinstance(kinds, str):
        raise UserInputError("kinds", "must be a sequence of kinds such as ('kp', 'ki').")
    kinds_t = tuple(str(k).lower() for k in kinds)
    d = len(initial_t)
    for field, seq in (("kinds", kinds_t), ("global_lower", lower_g), ("global_upper", upper_g),
                       ("names", tuple(names))):
        if len(seq) != d:
            raise UserInputError(field, f"has length {len(seq)}, expected {d} (one per initial value).")

    factors: dict[str, tuple[float, float]] = {"kp": tuple(kp_factors), "ki": tuple(ki_factors)}
    for kind, pair in (other_factors or {}).items():
        factors[str(kind).lower()] = tuple(pair)
    for kind, pair in factors.items():
        field = {"kp": "kp_factors", "ki": "ki_factors"}.get(kind, f"other_factors[{kind!r}]")
        if len(pair) != 2 or not (0.0 < pair[0] <= 1.0 <= pair[1] and pair[0] < pair[1]):
            raise UserInputError(field, f"must be (f_lo, f_hi) with 0 < f_lo <= 1 <= f_hi, f_lo < f_hi; got {pair}.")

    lower, upper, log_scale = [], [], []
    for i, (v, kind) in enumerate(zip(initial_t, kinds_t)):
        if kind not in factors:
            raise UserInputError(
                f"kinds[{i}]", f"no factor range for kind {kind!r}.",
                f"pass other_factors={{{kind!r}: (f_lo, f_hi)}}.",
            )
        if not lower_g[i] < upper_g[i]:
            raise UserInputError(f"global_upper[{i}]", f"must be above global_lower[{i}] = {lower_g[i]}.")
        if not lower_g[i] <= v <= upper_g[i]:
            raise UserInputError(
                f"initial[{i}]", f"initial value {v} lies outside the global bounds [{lower_g[i]}, {upper_g[i]}]."
            )
        if v == 0.0:
            raise UserInputError(
                f"initial[{i}]", "is zero, so a multiplicative local box around it is empty.",
                "give a nonzero initial value or build the ParameterBox directly.",
            )
        f_lo, f_hi = factors[kind]
        lo, hi = sorted((f_lo * v, f_hi * v))
        lo, hi = max(lo, lower_g[i]), min(hi, upper_g[i])
        if not lo < hi:
            raise UserInputError(
                f"initial[{i}]", f"the local box clipped to the global bounds is empty ([{lo}, {hi}]).",
                "widen the global bounds or the factor range.",
            )
        lower.append(lo)
        upper.append(hi)
        log_scale.append(lo > 0.0 and (kind in ("ki", "kd") or hi / lo >= LOG_SCALE_RATIO))

    return ParameterBox(tuple(names), tuple(lower), tuple(upper), initial_t, tuple(log_scale))
