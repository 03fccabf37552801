"""Named signal channels of a plant and their normalization rules.

A channel is one scalar signal with a role (manipulated variable, controlled variable, measured
disturbance), a physical unit and a nominal value. Its *normalization map* turns the physical value
into the dimensionless coordinate the controller works in:

* ``nominal_centered`` (the paper's map, used for CVs and disturbances):
  ``v_n = 1/2 + (v - v_nom) / (2 s)`` puts the nominal at 0.5 and ``v_nom ± s`` onto ``[0, 1]``;
* ``minmax`` (used for MVs): ``v_n = (v - lo) / (hi - lo)`` over the actuator bounds;
* ``identity``: ``v_n = v`` (for channels that are already dimensionless).

Every map is affine, ``v_n = offset + gain * v``, so the same arithmetic serves floats, NumPy arrays
and CasADi symbols, and the inverse is exact up to rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

Role = Literal["mv", "cv", "disturbance"]
NormalizationKind = Literal["nominal_centered", "minmax", "identity"]


@dataclass(frozen=True)
class NormalizationMap:
    """An affine map ``v_n = offset + gain * v`` and its exact inverse.

    Build it with :meth:`nominal_centered`, :meth:`minmax` or :meth:`identity`; ``kind`` and the
    defining numbers are kept so the map can be reported and serialized.
    """

    kind: NormalizationKind
    offset: float
    gain: float
    nominal: float | None = None
    span: float | None = None
    lower: float | None = None
    upper: float | None = None

    @classmethod
    def nominal_centered(cls, nominal: float, span: float) -> "NormalizationMap":
        if not (math.isfinite(span) and span > 0):
            raise ValueError(f"span must be a positive finite number, got {span!r}")
        gain = 1.0 / (2.0 * span)
        return cls("nominal_centered", 0.5 - nominal * gain, gain, nominal=nominal, span=span)

    @classmethod
    def minmax(cls, lower: float, upper: float) -> "NormalizationMap":
        if not (math.isfinite(lower) and math.isfinite(upper) and upper > lower):
            raise ValueError(f"minmax needs finite lower < upper, got [{lower!r}, {upper!r}]")
        gain = 1.0 / (upper - lower)
        return cls("minmax", -lower * gain, gain, lower=lower, upper=upper)

    @classmethod
    def identity(cls) -> "NormalizationMap":
        return cls("identity", 0.0, 1.0)

    def normalize(self, value):
        """Physical value (float, array or CasADi expression) -> normalized value."""
        if self.kind == "identity":
            return value
        if self.kind == "nominal_centered":
            # Written in the paper's form rather than offset + gain*v: it is exact at the nominal.
            return 0.5 + (value - self.nominal) / (2.0 * self.span)
        return (value - self.lower) / (self.upper - self.lower)

    def denormalize(self, value_n):
        """Normalized value -> physical value; the exact inverse of :meth:`normalize`."""
        if self.kind == "identity":
            return value_n
        if self.kind == "nominal_centered":
            return self.nominal + (value_n - 0.5) * (2.0 * self.span)
        return self.lower + value_n * (self.upper - self.lower)

    def to_dict(self) -> dict:
        out: dict = {"kind": self.kind}
        for key in ("nominal", "span", "lower", "upper"):
            value = getattr(self, key)
            if value is not None:
                out[key] = value
        return out

    @classmethod
    def from_dict(cls, data: dict) -> "NormalizationMap":
        """The inverse of :meth:`to_dict` (``ValueError`` for an unknown kind or missing numbers)."""
        kind = data.get("kind")
        try:
            if kind == "nominal_centered":
                return cls.nominal_centered(float(data["nominal"]), float(data["span"]))
            if kind == "minmax":
                return cls.minmax(float(data["lower"]), float(data["upper"]))
        except KeyError as exc:
            raise ValueError(f"a {kind} normalization needs {exc.args[0]!r}, got {data!r}") from None
        if kind == "identity":
            return cls.identity()
        raise ValueError(f"unknown normalization kind {kind!r}; expected nominal_centered, minmax or identity")


@dataclass(frozen=True)
class SourceMap:
    """Affine map from a model's own input coordinates to physical values: ``v = offset + scale * s``.

    The paper's gas preheater takes its disturbances in ``[0, 1]`` source coordinates
    (``m_in = 200 * d1`` kg/s); the identity map is used when the model takes physical values.
    """

    offset: float = 0.0
    scale: float = 1.0

    def to_physical(self, source):
        return self.offset + self.scale * source

    def to_source(self, physical):
        return (physical - self.offset) / self.scale


@dataclass(frozen=True)
class Channel:
    """One named scalar signal of the plant.

    Attributes:
        name: identifier used everywhere (controller specs, scenarios, reports).
        role: ``"mv"``, ``"cv"`` or ``"disturbance"``.
        unit: physical unit, free text (``"kg/s"``).
        nominal: nominal physical value.
        lower, upper: admissible physical range; for MVs these are the actuator bounds, for
            disturbances the range the model accepts; ``None`` if unbounded (CVs).
        normalization: the map to normalized coordinates.
        source_map: for disturbances, the map from the model's input coordinates to physical values.
        description: free text for reports and prompts.
        measured: for disturbances, whether the controller may read it (feedforward); an unmeasured one
            (a fouling, an upstream pressure no instrument reports) still moves the plant and is stepped
            by the scenario, and only feedback (a cascade's inner loop first) corrects it.
    """

    name: str
    role: Role
    unit: str
    nominal: float
    normalization: NormalizationMap
    lower: float | None = None
    upper: float | None = None
    source_map: SourceMap = SourceMap()
    description: str = ""
    measured: bool = True

    @property
    def nominal_n(self) -> float:
        """Nominal value in normalized coordinates."""
        return float(self.normalization.normalize(self.nominal))

    @property
    def bounds_n(self) -> tuple[float, float] | None:
        """The admissible range in normalized coordinates (ordered), or ``None`` if unbounded."""
        if self.lower is None or self.upper is None:
            return None
        a = float(self.normalization.normalize(self.lower))
        b = float(self.normalization.normalize(self.upper))
        return (min(a, b), max(a, b))


@dataclass(frozen=True)
class StateInfo:
    """One state of the model, kept in the model's own (possibly scaled) basis.

    ``physical = scale * x_model``; ``lower``/``upper`` bound the physical domain (e.g. a mass must
    stay positive) and are used by the simulation guards.
    """

    name: str
    unit: str
    scale: float
    nominal: float
    lower: float | None = None
    upper: float | None = None
    description: str = ""
