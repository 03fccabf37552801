"""Closed loops of the plant with an exported controller, integrated as the engine integrates.

The plant step is the engine's: RK4 (:func:`autoctl.simulation.engine.rk4_step`) with the engine's
substeps over one control interval, MVs held, and the measurement at instant ``k`` taken with the
MVs of the previous interval. The controller is any ``step(y, r, d) -> u`` in physical units (the
runtime controller, the compiled C step, the Structured Text interpreter), so each export is run
against the plant exactly as the engine ran the law.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from autoctl.plant.normalized import NormalizedPlant
from autoctl.simulation.engine import rk4_step


def plant_functions(plant, dt_control_s: float, rk4_substeps: int, *, secondary: bool = False):
    """``(advance(t, x, u, d) -> x_next, measure(t, x, u_prev, d) -> y)`` in physical MVs, CVs, disturbances;
    ``secondary``: ``y`` also holds the secondary measurements, after the CVs (what a cascade reads)."""
    nplant = NormalizedPlant(plant)
    t, x = ca.SX.sym("t"), ca.SX.sym("x", plant.n_states)
    u, d = ca.SX.sym("u", plant.n_mvs), ca.SX.sym("d", plant.n_disturbances)
    u_n, d_n = nplant.normalize_u(u), nplant.normalize_d(d)
    x_next = rk4_step(nplant.rhs_function, t, x, u_n, d_n, dt_control_s, rk4_substeps)
    y = nplant.y_physical(nplant.output_function(t, x, u_n, d_n))
    if secondary:
        y = ca.vertcat(y, plant.measurement_function(t, x, u, nplant.d_source(d_n)))
    return ca.Function("advance", [t, x, u, d], [x_next]), ca.Function("measure", [t, x, u, d], [y])


def run_closed_loop(step, plant, t, r, d, *, dt_control_s: float, rk4_substeps: int, secondary: bool = False):
    """``(y, u)`` trajectories of ``step`` on ``plant`` over the grid ``t`` with set-points ``r``, disturbances ``d``
    (``secondary``: the controller also reads the secondary measurements; ``y`` holds the CVs only)."""
    advance, measure = plant_functions(plant, dt_control_s, rk4_substeps, secondary=secondary)
    x, u_prev = plant.x_nominal.copy(), plant.u_nominal.copy()
    ys, us = [], []
    for k in range(len(t)):
        y = np.asarray(measure(t[k], x, u_prev, d[k]), float).ravel()
        u = np.asarray(step(y, r[k], d[k]), float).ravel()
        x = np.asarray(advance(t[k], x, u, d[k]), float).ravel()
        ys.append(y[:plant.n_cvs])
        us.append(u)
        u_prev = u
    return np.array(ys), np.array(us)


def max_relative_difference(a, b) -> float:
    """Largest ``|a - b|`` over time, per channel relative to that channel's largest ``|b|``."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = np.maximum(np.max(np.abs(b), axis=0), 1e-300)
    return float(np.max(np.abs(a - b) / scale))
