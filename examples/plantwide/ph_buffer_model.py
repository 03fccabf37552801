"""A buffered pH neutralization tank: the process gain triples one pH unit from the operating point.

Physics: a CSTR in which an acid feed (``F_a``: hydrochloric acid ``S0`` and acetic acid ``W0``) is
neutralized with sodium hydroxide (``F_b``, ``C_B0``); the reaction-invariant formulation of McAvoy,
Hsu & Lowenthal (*Ind. Eng. Chem. Process Des. Dev.* 11, 1972) and Gustafsson & Waller (*Chem. Eng.
Sci.* 38, 1983). The invariants are the chloride ``S``, the total acetate ``W`` and the sodium
``N`` (mol/L), in the tank and in each of three well-mixed sections of the sample line to the probe
(0.3 min each); the probe reads with a first-order lag (0.5 min):

    dS/dt = (F_a S0 - (F_a + F_b) S) / V      (W and N alike, N fed by F_b C_B0)
    dS_k/dt = (S_{k-1} - S_k) / tau_line       (W, N alike; k = 1..3)
    dpH_m/dt = (pH(S_3, W_3, N_3) - pH_m) / tau_probe

The pH follows from the charge balance ``[H+] + N = S + [OAc-]`` with ``[OAc-] = W Ka / (Ka + [H+])``;
``[OH-]`` is left out, which holds below the acetate's equivalence point (pH < 6.5:
``[OH-] < 3e-8 mol/L`` against a buffer of 0.017 mol/L), so ``[H+]`` is the positive root of a
quadratic. Past that point (``N > S + W``, only in a transient that overshoots it) the reading is
held at pH 10, where the real titration curve goes almost vertically.

The operating point is the buffer's centre, pH = pKa = 4.76 (``N - S = W / 2``), where the
titration curve is flattest: the buffer capacity ``ln 10 W Ka [H+] / (Ka + [H+])^2`` falls to a third
1 pH away. The tuning scenario's steps (0.1 normalized = 0.33 pH) see at most 1.3x the operating
point's gain; a controller tuned there to a gain margin near 2 can limit-cycle on a 1 pH step, which
is what the design's validation steps beyond the scenario (3x the scenario's steps) look for.
"""

from autoctl.plant import symbolic_math as sm

V = 10.0            # L
S0 = 0.05           # mol/L hydrochloric acid in the acid feed
W0 = 0.02           # mol/L acetic acid in the acid feed
C_B0 = 0.2          # mol/L NaOH in the titrant
KA = 1.75e-5        # acetic acid's dissociation constant (pKa 4.76)
TAU_PROBE = 0.5     # min
TAU_LINE = 0.3      # min, each of the sample line's sections
LINE_SECTIONS = 3
F_A_NOM = 1.0       # L/min
F_B_NOM = F_A_NOM * (S0 + W0 / 2) / C_B0   # L/min: N - S = W / 2 at steady state, pH = pKa
LN10 = 2.302585092994046
PH_PAST_EQUIVALENCE = 10.0


def solution_ph(s, w, n):
    """pH of a solution of chloride ``s``, total acetate ``w`` and sodium ``n`` (mol/L)."""
    excess = n - s
    b = KA + excess
    h = (-b + sm.sqrt(sm.fmax(b * b + 4 * KA * (w - excess), 0.0))) / 2
    return -sm.log(sm.fmax(h, 10.0 ** -PH_PAST_EQUIVALENCE)) / LN10


def ph_rhs(t, x, u, d):
    """Derivatives of x = [S, W, N, S_1, W_1, N_1, ..., S_3, W_3, N_3, pH_m]; u = [F_b], d = [F_a] (L/min)."""
    f_b, f_a = u[0], d[0]
    total = f_a + f_b
    out = [(f_a * S0 - total * x[0]) / V, (f_a * W0 - total * x[1]) / V, (f_b * C_B0 - total * x[2]) / V]
    for k in range(1, LINE_SECTIONS + 1):
        out += [(x[3 * k - 3 + i] - x[3 * k + i]) / TAU_LINE for i in range(3)]
    last = 3 * LINE_SECTIONS
    return out + [(solution_ph(x[last], x[last + 1], x[last + 2]) - x[last + 3]) / TAU_PROBE]


def ph_outputs(t, x, u, d):
    """The probe's pH."""
    return [x[3 * LINE_SECTIONS + 3]]


_TOTAL = F_A_NOM + F_B_NOM
S_NOM, W_NOM, N_NOM = F_A_NOM * S0 / _TOTAL, F_A_NOM * W0 / _TOTAL, F_B_NOM * C_B0 / _TOTAL
PH_NOM = float(solution_ph(S_NOM, W_NOM, N_NOM))
_SPECIES = (("S", S_NOM, "chloride"), ("W", W_NOM, "total acetate"), ("N", N_NOM, "sodium"))

MODEL_METADATA = {
    "name": "ph_buffer",
    "description": "Acid feed neutralized with NaOH in a CSTR at the acetate buffer's centre; base flow controls pH.",
    "functions": {"rhs": "ph_rhs", "outputs": "ph_outputs"},
    "time_unit": "min",
    "states": [
        *[{"name": name, "unit": "mol/L", "nominal": value, "lower": 0.0, "upper": 0.2,
           "description": f"{what} in the tank"} for name, value, what in _SPECIES],
        *[{"name": f"{name}_{k}", "unit": "mol/L", "nominal": value, "lower": 0.0, "upper": 0.2,
           "description": f"{what} in sample-line section {k}"}
          for k in range(1, LINE_SECTIONS + 1) for name, value, what in _SPECIES],
        {"name": "pH_m", "unit": "pH", "nominal": PH_NOM, "lower": 0.0, "upper": 14.0, "description": "probe reading"},
    ],
    "mvs": [{"name": "F_b", "unit": "L/min", "nominal": F_B_NOM, "bounds": [0.1, 0.5],
             "description": "NaOH titrant flow"}],
    "cvs": [{"name": "pH", "unit": "pH", "nominal": PH_NOM,
             "normalization": {"kind": "nominal_centered", "span": 5.0 / 3.0}, "description": "probe pH"}],
    "disturbances": [{"name": "F_a", "unit": "L/min", "nominal": F_A_NOM,
                      "normalization": {"kind": "nominal_centered", "span": 0.05}, "description": "acid feed flow"}],
}
