"""Whether a set-point step can be held at steady state within the MV bounds, before any simulation.

A scenario step asks the loops to hold CV ``i`` at ``r_i = y_i,nom + offset`` (normalized) with the
other controlled CVs at their nominal values. At steady state that is the nonlinear system

    f(x, u) = 0,   h_k(x, u) = r_k for every paired CV k,   spare MVs at nominal, disturbances nominal,

in the state ``x`` and the paired MVs ``u`` (as many unknowns as equations), solved on the normalized
plant from the nominal point (SciPy ``least_squares`` with the CasADi Jacobian, the MVs held inside
their normalized bounds). The step is *unreachable* when the solve converges to a point that leaves a
residual, with a paired MV on its bound or at a stationary point inside the bounds (a solve that fails
numerically decides nothing: the step is kept and the simulation judges it). An unreachable excursion
is taken the other way (both excursions then go one way, the second half the first); only where
neither direction can take the full step is it halved (down to a quarter). The scenario says so. A CV whose
steady-state gain to its MV is (near) zero at the operating point (an extremum, such as the maximum
yield of a Van de Vusse reactor) is named as such: integral action cannot hold a set-point beyond it.

A load step is the same question with the roles turned: disturbance ``d_j`` moved by an offset, every
paired CV held at its nominal value. Where the paired MVs cannot do that at steady state within their
bounds, no controller rejects the load, and a validation step of that size would judge the plant,
not the controller (:func:`rejectable_loads`).

Public API: :func:`reachable_offsets`, :func:`rejectable_loads`, :func:`holdable_point`.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..plant.normalized import NormalizedPlant

#: A steady state counts as found when every residual (normalized units per time unit, and
#: normalized CV units) is below this.
RESIDUAL_TOLERANCE = 1e-7
#: Fractions of the requested step tried in the requested direction before the other direction.
SHRINK_FACTORS = (1.0, 0.5, 0.25)
#: A paired steady-state gain below this fraction of the largest one counts as (near) zero.
ZERO_GAIN_FRACTION = 1e-3


def _solver(nplant: NormalizedPlant, cv_idx: list[int], mv_idx: list[int], d_n=None):
    """The steady-state residual and its Jacobian in ``z = [x; paired MVs]`` given the held CV values
    ``r``, with the disturbances at ``d_n`` (normalized; default their nominal values)."""
    p = nplant.plant
    x, up = ca.MX.sym("x", p.n_states), ca.MX.sym("u", len(mv_idx))
    r = ca.MX.sym("r", len(cv_idx))
    u = ca.MX(nplant.u_nominal_n.reshape(-1, 1))
    for k, j in enumerate(mv_idx):
        u[j] = up[k]
    d = ca.DM((nplant.d_nominal_n if d_n is None else np.asarray(d_n, float)).reshape(-1, 1))
    f = nplant.rhs_function(0.0, x, u, d)
    y = nplant.output_function(0.0, x, u, d)
    res = ca.vertcat(f, ca.vertcat(*[y[i] for i in cv_idx]) - r)
    z = ca.vertcat(x, up)
    fun = ca.Function("steady_residual", [z, r], [res, ca.jacobian(res, z)])
    return fun


def _solve(fun, z0, r, lower, upper, n_x: int) -> tuple[bool, str]:
    """``(reachable, why not)``: unreachable when the bounded solve converges to a point that leaves a
    residual, either with a paired MV on its bound or at a stationary point inside the bounds (the CV
    peaks there: its steady-state gain vanishes). A solve that fails numerically (a non-finite Jacobian
    at a square root's zero, say) decides nothing, and the step is kept for the simulation to judge."""
    from scipy.optimize import least_squares

    def residual(z):
        return np.asarray(fun(z, r)[0], float).ravel()

    def jacobian(z):
        return np.asarray(fun(z, r)[1], float)

    try:
        sol = least_squares(residual, z0, jac=jacobian, bounds=(lower, upper), xtol=1e-14, ftol=1e-14, gtol=1e-14,
                            max_nfev=200)
    except (ValueError, RuntimeError, np.linalg.LinAlgError):
        return True, ""
    if not np.all(np.isfinite(sol.fun)) or sol.status <= 0:
        return True, ""
    if np.max(np.abs(sol.fun), initial=0.0) <= RESIDUAL_TOLERANCE:
        return True, ""
    u, lo, hi = sol.x[n_x:], lower[n_x:], upper[n_x:]
    span = np.maximum(hi - lo, 1e-12)
    at_bound = [k for k in range(u.size) if u[k] - lo[k] <= 1e-6 * span[k] or hi[k] - u[k] <= 1e-6 * span[k]]
    if at_bound:
        return False, "an MV reaches its bound first"
    return False, ("the CV peaks inside the MV range (its steady-state gain to the MV is zero there, at "
                   f"normalized MV {', '.join(f'{v:.4g}' for v in u)}): the operating point is near an extremum")


def _bounded_problem(nplant: NormalizedPlant, mv_idx: list[int]):
    """``(lower, upper, z0)`` of the steady-state unknowns ``[x; paired MVs]``: the states' domains,
    the MVs' normalized bounds, the nominal point clipped inside them."""
    p = nplant.plant
    lo_u, hi_u = nplant.u_bounds_n
    x_lo = np.array([-np.inf if s.lower is None else s.lower / s.scale for s in p.states])
    x_hi = np.array([np.inf if s.upper is None else s.upper / s.scale for s in p.states])
    lower = np.concatenate([x_lo, lo_u[mv_idx]])
    upper = np.concatenate([x_hi, hi_u[mv_idx]])
    z0 = np.clip(np.concatenate([p.x_nominal, nplant.u_nominal_n[mv_idx]]), lower, upper)
    return lower, upper, z0


def holdable_point(plant, pairs, setpoints_n: dict[str, float], disturbances_n: dict[str, float]) -> tuple[bool, str]:
    """``(holdable, why not)``: whether the paired MVs can hold every paired CV at ``setpoints_n``
    (normalized; a paired CV not named at its nominal) with the disturbances at ``disturbances_n``
    (normalized; the others nominal), at steady state within the MV bounds (an operating point)."""
    nplant = plant if isinstance(plant, NormalizedPlant) else NormalizedPlant(plant)
    p = nplant.plant
    cvs, mvs, dists = [c.name for c in p.cvs], [m.name for m in p.mvs], [d.name for d in p.disturbances]
    cv_idx = [cvs.index(pr["cv"]) for pr in pairs]
    mv_idx = [mvs.index(pr["mv"]) for pr in pairs]
    d = nplant.d_nominal_n.copy()
    for name, value in disturbances_n.items():
        d[dists.index(name)] = value
    r = nplant.y_nominal_n[cv_idx].copy()
    for k, pr in enumerate(pairs):
        r[k] = setpoints_n.get(pr["cv"], r[k])
    lower, upper, z0 = _bounded_problem(nplant, mv_idx)
    return _solve(_solver(nplant, cv_idx, mv_idx, d), z0, r, lower, upper, p.n_states)


def rejectable_loads(plant, pairs, loads: dict[str, tuple[float, float]]) -> dict:
    """Per disturbance of ``loads`` (``{name: (first, second)}`` normalized offsets from its nominal):
    ``{"offsets": [first, second] or None, "notice": str | None}``, the offsets the paired MVs can
    reject at steady state (every paired CV held at its nominal value, spare MVs at theirs).

    An offset that cannot be rejected is cut to half, then a quarter, of itself; a direction with no
    rejectable cut is dropped (the kept one is then stepped twice, the second time half as far); with
    neither, ``offsets`` is None. A solve that fails numerically keeps the offset, as for set-points.
    """
    nplant = plant if isinstance(plant, NormalizedPlant) else NormalizedPlant(plant)
    p = nplant.plant
    cvs, mvs, dists = [c.name for c in p.cvs], [m.name for m in p.mvs], [d.name for d in p.disturbances]
    cv_idx = [cvs.index(pr["cv"]) for pr in pairs]
    mv_idx = [mvs.index(pr["mv"]) for pr in pairs]
    lower, upper, z0 = _bounded_problem(nplant, mv_idx)
    held = nplant.y_nominal_n[cv_idx]
    out = {}
    for name, requested in loads.items():
        j = dists.index(name)
        reasons: list[str] = []

        def rejectable(offset, j=j):
            d = nplant.d_nominal_n.copy()
            d[j] += offset
            ok, why_not = _solve(_solver(nplant, cv_idx, mv_idx, d), z0, held, lower, upper, p.n_states)
            if not ok and why_not not in reasons:
                reasons.append(why_not)
            return ok

        kept = [next((o * f for f in SHRINK_FACTORS if rejectable(o * f)), None) for o in map(float, requested)]
        why = f" ({'; '.join(reasons)})" if reasons else ""
        notes = [f"{o:+.3g} cannot be rejected at steady state within the MV bounds{why}; stepped {k:+.3g} instead"
                 for o, k in zip(requested, kept) if k is not None and k != o]
        if kept[0] is None and kept[1] is None:
            out[name] = {"offsets": None, "notice": (
                f"{name}: no load step of {', '.join(f'{o:+.3g}' for o in requested)} (nor a quarter of it) can be "
                f"rejected at steady state within the MV bounds{why}")}
            continue
        if kept[0] is None or kept[1] is None:
            lost = requested[0] if kept[0] is None else requested[1]
            only = kept[1] if kept[0] is None else kept[0]
            kept = [only, only / 2]
            notes.append(f"no {lost:+.3g} load (nor a quarter of it) can be rejected at steady state within the MV "
                         f"bounds{why}; both excursions go {'up' if only > 0 else 'down'} ({only:+.3g}, {only / 2:+.3g})")
        out[name] = {"offsets": [float(kept[0]), float(kept[1])],
                     "notice": (f"{name}: " + "; ".join(notes)) if notes else None}
    return out


def reachable_offsets(plant, pairs, step_n: float, *, steps: dict | None = None, gains=None) -> dict:
    """Per paired CV: ``{"offsets": [first, second], "requested": [+s, -s], "notice": str | None}``.

    ``pairs`` are ``{"cv", "mv"}`` dicts; ``steps`` per-CV step sizes (``MODEL_METADATA.control.setpoint_steps``)
    override ``step_n``; ``gains`` (the paired steady-state gains, normalized, per CV) name a near-zero gain.
    """
    nplant = plant if isinstance(plant, NormalizedPlant) else NormalizedPlant(plant)
    p = nplant.plant
    cvs, mvs = [c.name for c in p.cvs], [m.name for m in p.mvs]
    cv_idx = [cvs.index(pr["cv"]) for pr in pairs]
    mv_idx = [mvs.index(pr["mv"]) for pr in pairs]
    fun = _solver(nplant, cv_idx, mv_idx)
    lower, upper, z0 = _bounded_problem(nplant, mv_idx)
    y0 = nplant.y_nominal_n[cv_idx]
    top = max((abs(g) for g in (gains or {}).values()), default=0.0)
    out = {}
    for k, pr in enumerate(pairs):
        size = abs(float((steps or {}).get(pr["cv"], step_n)))

        reasons: list[str] = []

        def reachable(offset, k=k):
            r = y0.copy()
            r[k] += offset
            ok, why_not = _solve(fun, z0, r, lower, upper, p.n_states)
            if not ok and why_not not in reasons:
                reasons.append(why_not)
            return ok

        notes = []
        # The full step the other way first (a smaller step towards an extremum or a bound settles
        # slowly, its gain fading); smaller steps only where neither direction can take the full one.
        first, second = (size if reachable(size) else None), (-size if reachable(-size) else None)
        if first is None and second is None:
            first = next((size * f for f in SHRINK_FACTORS[1:] if reachable(size * f)), None)
            second = next((-size * f for f in SHRINK_FACTORS[1:] if reachable(-size * f)), None)
        gain = (gains or {}).get(pr["cv"])
        zero = gain is not None and top > 0 and abs(gain) <= ZERO_GAIN_FRACTION * top
        why = (f" (the steady-state gain {pr['cv']}/{pr['mv']} is {gain:.3g} at the operating point, near zero: "
               "it sits at an extremum of the CV)" if zero else (f" ({'; '.join(reasons)})" if reasons else ""))
        if first is None and second is None:
            out[pr["cv"]] = {"offsets": None, "requested": [size, -size], "notice": (
                f"{pr['cv']}: neither a +{size:g} nor a -{size:g} normalized set-point step (nor a quarter of it) can be "
                f"held at steady state within the MV bounds{why}")}
            continue
        if first is not None and abs(first) < size:
            notes.append(f"+{size:g} cannot be held at steady state{why}; stepped +{first:g} instead")
        if second is not None and abs(second) < size:
            notes.append(f"-{size:g} cannot be held at steady state{why}; stepped {second:g} instead")
        if first is None:
            first, second = second, second / 2
            notes.append(f"no upward step can be held at steady state{why}; both excursions go down "
                         f"({first:g}, {second:g})")
        elif second is None:
            second = first / 2
            notes.append(f"no downward step can be held at steady state{why}; both excursions go up "
                         f"({first:g}, {second:g})")
        out[pr["cv"]] = {"offsets": [float(first), float(second)], "requested": [size, -size],
                         "notice": (f"{pr['cv']}: " + "; ".join(notes)) if notes else None}
    return out

