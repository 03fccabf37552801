"""Stirred blending tank: level and concentration from two concentrate feeds; RGA 2.25, a 2x2 to decouple.

Physics: the stirred-tank blending process of the process-control textbooks (Seborg, Edgar,
Mellichamp & Doyle, *Process Dynamics and Control*: inlet streams of different mass fractions mixed
in a tank, outlet at the tank's composition), with a varying level and three inlets: a strong
concentrate ``w1`` (mass fraction c1 = 1.0), a weak one ``w2`` (c2 = 0.6), both manipulated, and a
diluent water stream ``w_w`` (c = 0), a measured disturbance. The outlet drains by gravity:

    A dh/dt      = w1 + w2 + w_w - w_out,               w_out = k sqrt(h)
    A h dx/dt    = w1 (c1 - x) + w2 (c2 - x) - w_w x    (x the tank's and the outlet's fraction)

Linearized at the nominal point (the right-hand side of the balance of x vanishes there, so the
level does not enter it), each row has one lag for both feeds, ``τ_h = 2 A h / w_out`` for the level
and ``τ_x = A h / w_out`` for the fraction, and the steady-state gains are

    Δh = R (Δw1 + Δw2),     Δx = ((c1 - x) Δw1 + (c2 - x) Δw2) / w_out,     R = 2 h / w_out

Both feeds raise both CVs. The pairing h <- w2, x <- w1 has the relative gain
``λ = (c1 - x) / (c1 - c2) = 2.25`` at x = 0.1 (the other pairing ``1 - λ = -1.25 < 0``): closing the
level loop halves the concentration loop's gain, and every level move upsets the concentration.
Because each row's dynamics are common to both feeds, ``G(s) = diag(lags) G(0)`` and the static
decoupler ``D = G(0)^-1 diag(G(0))`` decouples the linearized plant at every frequency; G(0) is well
conditioned in the normalized coordinates (condition number 7.2). The plant the static decoupler of
:mod:`autoctl.analysis.decoupling` is for.

Nominal point: w1 = w2 = 0.05, w_w = 0.7 m³/min (w_out = 0.8), h = 1 m, x = 0.1; A = 2 m²:
τ_h = 5 min, τ_x = 2.5 min. Expected pairing: h <- w2, x <- w1.
"""

from autoctl.plant.symbolic_math import fmax, sqrt

AREA = 2.0                       # m^2
C1, C2 = 1.0, 0.65               # mass fractions of the two concentrates
W1_NOM, W2_NOM, WW_NOM = 0.1, 0.1, 0.6       # m^3/min
H_NOM = 1.0                      # m
W_OUT_NOM = W1_NOM + W2_NOM + WW_NOM
X_NOM = (W1_NOM * C1 + W2_NOM * C2) / W_OUT_NOM   # 0.20625
K_OUT = W_OUT_NOM / H_NOM ** 0.5                   # m^2.5/min, so that w_out balances the inlets at nominal


def blending_rhs(t, state, w, d):
    """[dh/dt (m/min), dx/dt (1/min)] for state [h, x], feeds w = [w1, w2] and water d = [w_w] (m^3/min)."""
    h, x = state[0], state[1]
    w_out = K_OUT * sqrt(fmax(h, 0.0))
    volume = AREA * fmax(h, 1e-3)
    return [(w[0] + w[1] + d[0] - w_out) / AREA,
            (w[0] * (C1 - x) + w[1] * (C2 - x) - d[0] * x) / volume]


def blending_outputs(t, state, w, d):
    """[level h (m), outlet mass fraction x]."""
    return [state[0], state[1]]


MODEL_METADATA = {
    "name": "blending_tank",
    "description": "Stirred blending tank, two concentrate feeds and a water stream; level and concentration (min).",
    "functions": {"rhs": "blending_rhs", "outputs": "blending_outputs"},
    "time_unit": "min",
    "states": [
        {"name": "h", "unit": "m", "nominal": H_NOM, "lower": 0.0, "upper": 3.0, "description": "tank level"},
        {"name": "x", "unit": "-", "nominal": X_NOM, "lower": 0.0, "upper": 1.0, "description": "mass fraction in the tank"},
    ],
    "mvs": [
        {"name": "w1", "unit": "m^3/min", "nominal": W1_NOM, "bounds": [0.0, 0.2], "description": "strong concentrate feed"},
        {"name": "w2", "unit": "m^3/min", "nominal": W2_NOM, "bounds": [0.0, 0.2], "description": "weak concentrate feed"},
    ],
    "cvs": [
        {"name": "level", "unit": "m", "nominal": H_NOM, "normalization": {"kind": "nominal_centered", "span": 0.1},
         "description": "tank level"},
        {"name": "conc", "unit": "-", "nominal": X_NOM, "normalization": {"kind": "nominal_centered", "span": 0.04},
         "description": "outlet mass fraction"},
    ],
    "disturbances": [
        {"name": "w_w", "unit": "m^3/min", "nominal": WW_NOM, "bounds": [0.56, 0.64],
         "normalization": {"kind": "nominal_centered", "span": 0.08}, "description": "diluent water flow"},
    ],
    "constants": {"A": AREA, "c1": C1, "c2": C2},
}
