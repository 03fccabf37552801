"""Wood-Berry binary distillation column: a 2x2 plant with dead times, as Padé states; time in minutes.

Physics: the methanol-water pilot column of Wood & Berry (Chem. Eng. Sci. 28, 1973), identified as
first-order-plus-dead-time transfer functions from reflux R and steam S (lb/min) to the top and
bottom compositions x_D and x_B (mol % methanol), and from the feed flow F (lb/min):

    x_D = 12.8 e^{-1 s}/(16.7 s + 1) R - 18.9 e^{-3 s}/(21 s + 1) S + 3.8 e^{-8.1 s}/(14.9 s + 1) F
    x_B =  6.6 e^{-7 s}/(10.9 s + 1) R - 19.4 e^{-3 s}/(14.4 s + 1) S + 4.9 e^{-3.4 s}/(13.2 s + 1) F

Each term is one first-order lag followed by a second-order Padé approximation of its delay
``e^{-θs} ≈ (1 - θs/2 + θ²s²/12)/(1 + θs/2 + θ²s²/12)``: three states per term, 18 states. Inputs
and outputs are deviations from the nominal point R = 1.95, S = 1.71, F = 2.45 lb/min,
x_D = 96.25, x_B = 0.5 mol %.

Expected pairing: x_D <-> R and x_B <-> S. The steady-state relative gain of that diagonal is
λ11 = 2.01 (Niederlinski index 0.50 > 0), the off-diagonal pairing has λ12 = -1.01 < 0. The loops
interact strongly (λ11 = 2), so each must be detuned; the bottom loop also carries a 3 min delay
and the cross term R -> x_B a 7 min delay.
"""

R_NOM, S_NOM, F_NOM = 1.95, 1.71, 2.45       # lb/min
XD_NOM, XB_NOM = 96.25, 0.5                  # mol %

# (output, input, gain, time constant (min), dead time (min)); input 0 = R, 1 = S, 2 = F.
TERMS = (
    (0, 0, 12.8, 16.7, 1.0), (0, 1, -18.9, 21.0, 3.0), (0, 2, 3.8, 14.9, 8.1),
    (1, 0, 6.6, 10.9, 7.0), (1, 1, -19.4, 14.4, 3.0), (1, 2, 4.9, 13.2, 3.4),
)


def wood_berry_rhs(t, x, u, d):
    """Per term: lag state z, Padé states p1, p2 (all in mol %)."""
    inputs = [u[0] - R_NOM, u[1] - S_NOM, d[0] - F_NOM]
    out = []
    for k, (_, j, gain, tau, theta) in enumerate(TERMS):
        z, p1, p2 = x[3 * k], x[3 * k + 1], x[3 * k + 2]
        out += [(gain * inputs[j] - z) / tau, p2, z - 12.0 / theta ** 2 * p1 - 6.0 / theta * p2]
    return out


def wood_berry_outputs(t, x, u, d):
    """[x_D, x_B] (mol %): each term's delayed lag output is z - (12/θ) p2."""
    y = [XD_NOM, XB_NOM]
    for k, (i, _, _, _, theta) in enumerate(TERMS):
        y[i] = y[i] + x[3 * k] - 12.0 / theta * x[3 * k + 2]
    return y


MODEL_METADATA = {
    "name": "wood_berry",
    "description": "Wood-Berry methanol-water column, FOPDT transfer functions with 2nd-order Padé delays; minutes.",
    "functions": {"rhs": "wood_berry_rhs", "outputs": "wood_berry_outputs"},
    "time_unit": "min",
    "states": [
        {"name": f"{kind}_{i}{j}", "unit": "mol %", "nominal": 0.0,
         "description": f"{kind} state of the term input {j} -> output {i}"}
        for (i, j, *_) in TERMS for kind in ("lag", "pade1", "pade2")
    ],
    "mvs": [
        {"name": "R", "unit": "lb/min", "nominal": R_NOM, "bounds": [1.45, 2.45], "description": "reflux flow"},
        {"name": "S", "unit": "lb/min", "nominal": S_NOM, "bounds": [1.21, 2.21], "description": "reboiler steam flow"},
    ],
    "cvs": [
        {"name": "x_D", "unit": "mol %", "nominal": XD_NOM, "normalization": {"kind": "nominal_centered", "span": 1.0},
         "description": "distillate methanol fraction"},
        {"name": "x_B", "unit": "mol %", "nominal": XB_NOM, "normalization": {"kind": "nominal_centered", "span": 1.0},
         "description": "bottoms methanol fraction"},
    ],
    "disturbances": [
        {"name": "F", "unit": "lb/min", "nominal": F_NOM, "bounds": [2.0, 2.9],
         "normalization": {"kind": "nominal_centered", "span": 0.2}, "description": "feed flow"},
    ],
}
