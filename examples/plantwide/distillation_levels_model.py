"""Binary distillation column with free condenser and reboiler holdups: 4x4, two level integrators, 43 states.

Physics: Skogestad's "column A" (S. Skogestad, *Dynamics and control of distillation columns: a
tutorial introduction*, Trans. IChemE 75 A, 1997, and Skogestad & Postlethwaite, *Multivariable
Feedback Control*, 2nd ed., 2005, §13.4 / the ``cola`` model): a binary column with 41 theoretical
stages (stage 1 the reboiler, stage 41 the total condenser), feed of saturated liquid on stage 21,
constant relative volatility alpha = 1.5, constant molar flows, no vapour holdup, liquid holdup
M = 0.5 kmol on every stage. Nominal: F = 1 kmol/min, z_F = 0.5, reflux L = 2.706 and boilup V = 3.206
kmol/min, D = B = 0.5 kmol/min, x_D = 0.99, x_B = 0.01 (the steady state below, solved to 1e-15).
Linear liquid-flow (weir) dynamics are left out (tau_L = 0.063 min), as in the textbook's
composition-only model.

Here the condenser and reboiler holdups M_D and M_B are states (nominal 0.5 kmol each) and the
distillate D and bottoms B are MVs beside L and V, as on a real column before its level loops are
closed:

    dM_D/dt = V - L - D,  M_D dx_D/dt = V (y_40 - x_D)
    dM_B/dt = L + F - V - B,  M_B dx_B/dt = (L + F)(x_2 - x_B) - V (y_B - x_B)

At the steady state the levels do not act on the compositions (y_40 = x_D), so the two level
integrators are invisible to x_D and x_B, and D and B move only the levels: the LV configuration
pairs x_D-L, x_B-V, M_D-D, M_B-B (Skogestad 1997, Table 2).
"""

N_STAGES = 41
FEED_STAGE = 21           # 1-based
ALPHA = 1.5               # relative volatility
F, Z_F = 1.0, 0.5         # kmol/min, feed mole fraction (saturated liquid)
M = 0.5                   # kmol, liquid holdup of every tray
L_NOM, V_NOM, D_NOM, B_NOM = 2.706, 3.206, 0.5, 0.5  # kmol/min
M_D_NOM = M_B_NOM = 0.5   # kmol, condenser and reboiler holdups
#: Steady state at the nominal flows (liquid mole fraction of the light component, stage 1 .. 41).
X_NOM = [
    0.0100039994, 0.0142665376, 0.0197312055, 0.0267032895, 0.0355440213, 0.0466671485,
    0.0605254031, 0.0775820122, 0.0982627440, 0.1228866650, 0.1515799244, 0.1841864815,
    0.2202001283, 0.2587474861, 0.2986448465, 0.3385302471, 0.3770433443, 0.4130048366,
    0.4455474005, 0.4741711711, 0.4987256301, 0.5264884680, 0.5577503373, 0.5921398838,
    0.6290118961, 0.6674739816, 0.7064616320, 0.7448510893, 0.7815859405, 0.8157881364,
    0.8468300516, 0.8743580078, 0.8982723558, 0.9186787121, 0.9358272444, 0.9500537142,
    0.9617305105, 0.9712307644, 0.9789050909, 0.9850686873, 0.9899960006,
]


def column_rhs(t, s, u, d):
    """Derivatives (1/min, kmol/min) of the 41 mole fractions and the holdups M_D, M_B; u = L, V, D, B (kmol/min)."""
    L, V, D, B = u[0], u[1], u[2], u[3]
    x, m_d, m_b = s[:N_STAGES], s[N_STAGES], s[N_STAGES + 1]
    y = [ALPHA * x[i] / (1 + (ALPHA - 1) * x[i]) for i in range(N_STAGES)]
    liquid = [L + F if i < FEED_STAGE else L for i in range(N_STAGES)]  # leaving stage i+1 (0-based i)
    dx = [(liquid[1] * (x[1] - x[0]) - V * (y[0] - x[0])) / m_b]
    for i in range(1, N_STAGES - 1):
        feed = F * Z_F if i == FEED_STAGE - 1 else 0.0
        dx.append((liquid[i + 1] * x[i + 1] + V * y[i - 1] - liquid[i] * x[i] - V * y[i] + feed) / M)
    dx.append(V * (y[N_STAGES - 2] - x[N_STAGES - 1]) / m_d)
    return dx + [V - L - D, L + F - V - B]


def column_outputs(t, s, u, d):
    """x_D, x_B (mole fraction) and the condenser and reboiler holdups (kmol)."""
    return [s[N_STAGES - 1], s[0], s[N_STAGES], s[N_STAGES + 1]]


MODEL_METADATA = {
    "name": "distillation_column_levels",
    "description": "Skogestad's column A with condenser and reboiler holdups: 4x4 (L, V, D, B; x_D, x_B, M_D, M_B).",
    "functions": {"rhs": "column_rhs", "outputs": "column_outputs"},
    "time_unit": "min",
    "states": [{"name": f"x{i + 1}", "unit": "mol/mol", "nominal": X_NOM[i], "lower": 0.0, "upper": 1.0,
                "description": f"liquid mole fraction on stage {i + 1}"} for i in range(N_STAGES)] + [
        {"name": "M_D", "unit": "kmol", "nominal": M_D_NOM, "lower": 0.05, "upper": 1.0, "description": "condenser holdup"},
        {"name": "M_B", "unit": "kmol", "nominal": M_B_NOM, "lower": 0.05, "upper": 1.0, "description": "reboiler holdup"},
    ],
    "mvs": [
        {"name": "L", "unit": "kmol/min", "nominal": L_NOM, "bounds": [2.0, 3.4], "description": "reflux flow"},
        {"name": "V", "unit": "kmol/min", "nominal": V_NOM, "bounds": [2.5, 3.9], "description": "boilup"},
        {"name": "D", "unit": "kmol/min", "nominal": D_NOM, "bounds": [0.0, 1.2], "description": "distillate flow"},
        {"name": "B", "unit": "kmol/min", "nominal": B_NOM, "bounds": [0.0, 1.2], "description": "bottoms flow"},
    ],
    "cvs": [
        {"name": "xD", "unit": "mol/mol", "nominal": X_NOM[-1], "normalization": {"kind": "nominal_centered", "span": 0.01},
         "description": "distillate composition"},
        {"name": "xB", "unit": "mol/mol", "nominal": X_NOM[0], "normalization": {"kind": "nominal_centered", "span": 0.01},
         "description": "bottoms composition"},
        {"name": "MD", "unit": "kmol", "nominal": M_D_NOM, "normalization": {"kind": "nominal_centered", "span": 0.4},
         "description": "condenser holdup (level)"},
        {"name": "MB", "unit": "kmol", "nominal": M_B_NOM, "normalization": {"kind": "nominal_centered", "span": 0.4},
         "description": "reboiler holdup (level)"},
    ],
    "disturbances": [],
}
