"""A generated suite of SISO transfer-function plants, written as autoctl source models.

Seven classes, ``n`` plants each, drawn from one seeded generator (the same seed writes the same
files):

* ``first_order_fast`` / ``first_order_slow``: ``K / (τ s + 1)`` with τ in [1e-3, 1e-1] / [10, 1e3];
* ``first_order_unstable``: ``K / (τ s - 1)``, τ in [0.5, 50];
* ``fopdt_pade``: ``K e^{-θs} / (τ s + 1)``, θ/τ in [0.05, 2], delay as a 2nd-order Padé approximation;
* ``second_order_stable``: ``K ωn² / (s² + 2ζωn s + ωn²)``, ζ in [0.2, 2], ωn in [0.01, 10];
* ``second_order_unstable``: ``K / ((τ1 s - 1)(τ2 s + 1))``, τ1 in [1, 50], τ2/τ1 in [0.02, 0.3];
* ``higher_order``: ``K / Π (τ_i s + 1)``, 3 to 6 lags with τ_i spread over a decade around τ in [0.1, 100].

Gains K have either sign, |K| in [0.1, 10]; the actuator half-range w is drawn in [0.1, 100] (wide
ranges included) and the CV span so that the normalized gain ``K w / span`` lies in [0.5, 5]. Half the
plants use ``time_unit = "min"``. Each model is the controllable canonical state space of its
transfer function, around the nominal point ``x = 0``, ``u = u_nom``, ``y = y_nom``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

CLASSES = ("first_order_fast", "first_order_slow", "first_order_unstable", "fopdt_pade", "second_order_stable",
           "second_order_unstable", "higher_order")

_TEMPLATE = '''"""Generated SISO plant {name}: {description}."""

A = {A}
B = {B}
C = {C}
U_NOM = {u_nom!r}
Y_NOM = {y_nom!r}


def rhs(t, x, u, d):
    n = len(A)
    return [sum(A[i][j] * x[j] for j in range(n)) + B[i] * (u[0] - U_NOM) for i in range(n)]


def outputs(t, x, u, d):
    return [Y_NOM + sum(C[j] * x[j] for j in range(len(C)))]


MODEL_METADATA = {{
    "name": "{name}",
    "description": "{description}",
    "functions": {{"rhs": "rhs", "outputs": "outputs"}},
    "time_unit": "{unit}",
    "states": [{states}],
    "mvs": [{{"name": "u", "unit": "", "nominal": U_NOM, "bounds": [{u_lo!r}, {u_hi!r}]}}],
    "cvs": [{{"name": "y", "unit": "", "nominal": Y_NOM, "normalization": {{"kind": "nominal_centered", "span": {span!r}}}}}],
}}
'''


def _log_uniform(rng, lo, hi):
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def _pade2(theta):
    """Numerator and denominator of the 2nd-order Padé approximation of e^{-θs} (highest power first)."""
    return np.array([theta ** 2 / 12, -theta / 2, 1.0]), np.array([theta ** 2 / 12, theta / 2, 1.0])


def _draw(cls: str, rng):
    """(numerator, denominator, description) of one plant of class ``cls`` (gain 1; K applied later)."""
    if cls == "first_order_fast":
        tau = _log_uniform(rng, 1e-3, 1e-1)
        return np.array([1.0]), np.array([tau, 1.0]), f"1/({tau:.4g} s + 1)"
    if cls == "first_order_slow":
        tau = _log_uniform(rng, 10, 1000)
        return np.array([1.0]), np.array([tau, 1.0]), f"1/({tau:.4g} s + 1)"
    if cls == "first_order_unstable":
        tau = _log_uniform(rng, 0.5, 50)
        return np.array([-1.0]), np.array([tau, -1.0]), f"1/({tau:.4g} s - 1) (sign so the static gain is K)"
    if cls == "fopdt_pade":
        tau = _log_uniform(rng, 0.1, 100)
        theta = tau * _log_uniform(rng, 0.05, 2.0)
        pn, pd = _pade2(theta)
        return pn, np.polymul([tau, 1.0], pd), f"exp(-{theta:.4g} s)/({tau:.4g} s + 1), 2nd-order Pade"
    if cls == "second_order_stable":
        zeta, wn = rng.uniform(0.2, 2.0), _log_uniform(rng, 0.01, 10)
        return np.array([wn ** 2]), np.array([1.0, 2 * zeta * wn, wn ** 2]), f"wn={wn:.4g}, zeta={zeta:.3g}"
    if cls == "second_order_unstable":
        t1 = _log_uniform(rng, 1, 50)
        t2 = t1 * _log_uniform(rng, 0.02, 0.3)
        return np.array([-1.0]), np.polymul([t1, -1.0], [t2, 1.0]), f"1/(({t1:.4g} s - 1)({t2:.4g} s + 1))"
    if cls == "higher_order":
        n = int(rng.integers(3, 7))
        tau = _log_uniform(rng, 0.1, 100)
        taus = tau * np.exp(rng.uniform(np.log(0.3), np.log(3.0), size=n))
        den = np.array([1.0])
        for t in taus:
            den = np.polymul(den, [t, 1.0])
        return np.array([1.0]), den, "1/" + "".join(f"({t:.3g} s + 1)" for t in taus)
    raise ValueError(cls)


def _canonical(num, den):
    """Controllable canonical (A, B, C) of a strictly proper num/den (den monic after scaling)."""
    den = np.asarray(den, float)
    num = np.asarray(num, float) / den[0]
    den = den / den[0]
    n = len(den) - 1
    num = np.concatenate([np.zeros(n - len(num) + 1), num]) if len(num) <= n else num
    d0 = num[0] if len(num) == n + 1 else 0.0
    num = num[1:] - d0 * den[1:] if len(num) == n + 1 else num
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1, :] = -den[1:][::-1]
    B = np.zeros(n)
    B[-1] = 1.0
    C = num[::-1][:n] if len(num) >= n else np.concatenate([num[::-1], np.zeros(n - len(num))])
    return A, B, C, d0


def write_suite(folder: str | Path, *, n_per_class: int = 20, seed: int = 0) -> list[tuple[str, Path]]:
    """Write the suite's source models into ``folder``; returns ``[(class, path)]``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    out = []
    for cls in CLASSES:
        for k in range(n_per_class):
            num, den, text = _draw(cls, rng)
            gain = float(rng.choice([-1.0, 1.0]) * _log_uniform(rng, 0.1, 10))
            A, B, C, d0 = _canonical(gain * num, den)
            if abs(d0) > 0:
                raise ValueError("the suite writes strictly proper plants only")
            w = _log_uniform(rng, 0.1, 100)
            span = abs(gain) * w / _log_uniform(rng, 0.5, 5)
            u_nom = float(np.round(rng.uniform(-1, 1) * w, 3))
            unit = "min" if k % 2 else "s"
            name = f"{cls}_{k:02d}"
            states = ", ".join(f'{{"name": "x{i}", "nominal": 0.0}}' for i in range(len(B)))
            src = _TEMPLATE.format(name=name, description=f"K={gain:.4g} * {text}", A=repr(A.tolist()),
                                   B=repr(B.tolist()), C=repr([float(c) for c in C]), u_nom=u_nom, y_nom=1.0,
                                   unit=unit, states=states, u_lo=u_nom - w, u_hi=u_nom + w, span=float(span))
            path = folder / f"{name}.py"
            path.write_text(src, encoding="utf-8")
            out.append((cls, path))
    return out
