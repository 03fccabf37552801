"""The normalized wrapper: the plant as the controller sees it.

The state stays in the model's own basis; MVs, CVs and disturbances are mapped channel by channel
(:class:`~autoctl.plant.channels.NormalizationMap`)::

    dx/dt = f(t, x, U^-1(u_n), S(D^-1(d_n)))        y_n = N_y(h(t, x, U^-1(u_n), S(D^-1(d_n))))

where ``U^-1`` and ``D^-1`` denormalize MVs and disturbances and ``S`` maps physical disturbances to
the model's source coordinates. Both forms are available: CasADi functions (:attr:`rhs_function`,
:attr:`output_function`, symbolic or callback-backed) and NumPy methods.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .contract import PlantContract


@dataclass(frozen=True)
class NormalizedPlant:
    """A :class:`PlantContract` in normalized input/output coordinates.

    Vectors: ``u_n`` shape ``(n_mvs,)``, ``d_n`` shape ``(n_disturbances,)``, ``y_n`` shape
    ``(n_cvs,)``; ``x`` in the model's basis.
    """

    plant: PlantContract
    rhs_function: ca.Function = field(init=False, repr=False)
    output_function: ca.Function = field(init=False, repr=False)
    #: (t, x, u_n, d_n) -> m_n, the secondary measurements normalized; None without measurements
    measurement_function: ca.Function | None = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        p = self.plant
        sym = ca.SX if p.is_traceable else ca.MX
        t, x = sym.sym("t"), sym.sym("x", p.n_states)
        u_n, d_n = sym.sym("u_n", p.n_mvs), sym.sym("d_n", p.n_disturbances)
        u, d_src = self.u_physical(u_n), self.d_source(d_n)
        xdot = p.rhs_function(t, x, u, d_src)
        y_n = self.normalize_y(p.output_function(t, x, u, d_src))
        names = ["t", "x", "u_n", "d_n"]
        object.__setattr__(self, "rhs_function", ca.Function("normalized_rhs", [t, x, u_n, d_n], [xdot], names, ["xdot"]))
        object.__setattr__(
            self, "output_function", ca.Function("normalized_outputs", [t, x, u_n, d_n], [y_n], names, ["y_n"])
        )
        if p.measurement_function is not None:
            m_n = self._apply(p.measurements, p.measurement_function(t, x, u, d_src), inverse=False)
            object.__setattr__(self, "measurement_function",
                               ca.Function("normalized_measurements", [t, x, u_n, d_n], [m_n], names, ["m_n"]))

    # ----------------------------------------------------------------- channel maps (vectorized)
    def _apply(self, channels, value, inverse: bool):
        if isinstance(value, (ca.SX, ca.MX, ca.DM)):
            parts = [
                (c.normalization.denormalize if inverse else c.normalization.normalize)(value[i])
                for i, c in enumerate(channels)
            ]
            return ca.vertcat(*parts) if parts else value
        value = np.asarray(value, float)
        out = np.empty_like(value)
        for i, c in enumerate(channels):
            fn = c.normalization.denormalize if inverse else c.normalization.normalize
            out[..., i] = fn(value[..., i])
        return out

    def normalize_m(self, m):
        """Physical secondary measurements -> normalized."""
        return self._apply(self.plant.measurements, m, inverse=False)

    def normalize_u(self, u):
        """Physical MVs -> normalized (last axis = channels)."""
        return self._apply(self.plant.mvs, u, inverse=False)

    def u_physical(self, u_n):
        """Normalized MVs -> physical."""
        return self._apply(self.plant.mvs, u_n, inverse=True)

    def normalize_y(self, y):
        return self._apply(self.plant.cvs, y, inverse=False)

    def y_physical(self, y_n):
        return self._apply(self.plant.cvs, y_n, inverse=True)

    def normalize_d(self, d):
        """Physical disturbances -> normalized."""
        return self._apply(self.plant.disturbances, d, inverse=False)

    def d_physical(self, d_n):
        return self._apply(self.plant.disturbances, d_n, inverse=True)

    def d_source(self, d_n):
        """Normalized disturbances -> the model's source coordinates."""
        phys = self.d_physical(d_n)
        chans = self.plant.disturbances
        if isinstance(phys, (ca.SX, ca.MX, ca.DM)):
            parts = [c.source_map.to_source(phys[i]) for i, c in enumerate(chans)]
            return ca.vertcat(*parts) if parts else phys
        out = np.empty_like(phys)
        for i, c in enumerate(chans):
            out[..., i] = c.source_map.to_source(phys[..., i])
        return out

    # ----------------------------------------------------------------- nominal point
    @property
    def u_nominal_n(self) -> np.ndarray:
        return np.array([c.nominal_n for c in self.plant.mvs], float)

    @property
    def y_nominal_n(self) -> np.ndarray:
        return np.array([c.nominal_n for c in self.plant.cvs], float)

    @property
    def d_nominal_n(self) -> np.ndarray:
        return np.array([c.nominal_n for c in self.plant.disturbances], float)

    @property
    def u_bounds_n(self) -> tuple[np.ndarray, np.ndarray]:
        """Actuator bounds in normalized coordinates: (lower, upper), each ``(n_mvs,)``."""
        pairs = [c.bounds_n for c in self.plant.mvs]
        return np.array([p[0] for p in pairs], float), np.array([p[1] for p in pairs], float)

    # ----------------------------------------------------------------- numeric evaluation
    def rhs(self, t: float, x, u_n, d_n) -> np.ndarray:
        """Normalized dynamics, numerically: dx/dt in the model's basis."""
        return np.asarray(self.rhs_function(t, x, u_n, d_n), float).ravel()

    def outputs(self, t: float, x, u_n, d_n) -> np.ndarray:
        """Normalized outputs ``y_n``."""
        return np.asarray(self.output_function(t, x, u_n, d_n), float).ravel()
