"""The result of one closed-loop (or open-loop) simulation."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class SimulationResult:
    """Trajectories on the control grid, in physical and normalized coordinates.

    Sample ``k`` is the control instant ``t[k] = k * dt_control_s``: ``y_n[k]`` is the measurement
    the controller saw, ``u_n[k]`` the MV it applied over ``[t[k], t[k+1])``, ``x[k]`` the state at
    ``t[k]`` (model basis). All arrays are ``(n_steps, n_channels)``.

    A failed run (non-finite values, a state leaving its physical domain) is still a result:
    ``failed`` is True, ``failure_reason`` says why and ``failure_time_s`` when; the arrays hold what
    was computed (possibly NaN after the failure).
    """

    t: np.ndarray
    state_names: tuple[str, ...]
    cv_names: tuple[str, ...]
    mv_names: tuple[str, ...]
    disturbance_names: tuple[str, ...]
    x: np.ndarray
    x_physical: np.ndarray
    y_n: np.ndarray
    r_n: np.ndarray
    u_n: np.ndarray
    u_cmd_n: np.ndarray
    d_n: np.ndarray
    y: np.ndarray
    r: np.ndarray
    u: np.ndarray
    d: np.ndarray
    x_final: np.ndarray
    theta: np.ndarray = field(default_factory=lambda: np.zeros(0))
    u_lower_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    u_upper_n: np.ndarray = field(default_factory=lambda: np.zeros(0))
    failed: bool = False
    failure_reason: str | None = None
    failure_time_s: float | None = None
    dt_control_s: float = 0.25

    @property
    def e_n(self) -> np.ndarray:
        """Normalized tracking error ``r_n - y_n``, ``(n_steps, n_cvs)``."""
        return self.r_n - self.y_n

    def channel(self, name: str) -> np.ndarray:
        """The physical trajectory of a named channel or state."""
        for names, data in ((self.cv_names, self.y), (self.mv_names, self.u), (self.disturbance_names, self.d),
                            (self.state_names, self.x_physical)):
            if name in names:
                return data[:, names.index(name)]
        raise KeyError(name)

    def __iter__(self):
        # Unpacks like python-control's time responses: t, y, u = result
        return iter((self.t, self.y, self.u))
