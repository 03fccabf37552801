"""Binary distillation column in LV configuration, 41 states: large, ill-conditioned, slow.

Physics: Skogestad's "column A" (S. Skogestad, *Dynamics and control of distillation columns: a
tutorial introduction*, Trans. IChemE 75 A, 1997, and Skogestad & Postlethwaite, *Multivariable
Feedback Control*, 2nd ed., 2005, §13.4 / the ``cola`` model): a binary column with 41 theoretical
stages (stage 1 the reboiler, stage 41 the total condenser), feed of saturated liquid on stage 21,
constant relative volatility alpha = 1.5, constant molar flows, no vapour holdup, liquid holdup
M = 0.5 kmol on every stage. Nominal: F = 1 kmol/min, z_F = 0.5, reflux L = 2.706 and boilup V = 3.206
kmol/min, D = B = 0.5 kmol/min, x_D = 0.99, x_B = 0.01 (the steady state below, solved to 1e-15).
Linear liquid-flow (weir) dynamics are left out (tau_L = 0.063 min), as in the textbook's
composition-only model.

LV configuration with perfect level control: D = V - L and B = L + F - V. The 41 states are the liquid
mole fractions. Steady-state gains (x_D, x_B per kmol/min of L, V): [[0.875, -0.862], [1.085, -1.098]]
(87.5 and -86.2 in % per kmol/min, the textbook's values), relative gain lambda_11 = 40 (the textbook
quotes 35-40), slowest time constant 194 min, fastest 0.2 min: the classic ill-conditioned column
(singular values 1.97 and 0.012: moving x_D and x_B in the same direction takes ~100 times the flow
that moving them apart does).
"""

N_STAGES = 41
FEED_STAGE = 21           # 1-based
ALPHA = 1.5               # relative volatility
F, Z_F = 1.0, 0.5         # kmol/min, feed mole fraction (saturated liquid)
M = 0.5                   # kmol, liquid holdup of every stage
L_NOM, V_NOM = 2.706, 3.206  # kmol/min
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


def column_rhs(t, x, u, d):
    """dx_i/dt (1/min) of the 41 liquid mole fractions for reflux L = u[0] and boilup V = u[1] (kmol/min)."""
    L, V = u[0], u[1]
    D, B = V - L, L + F - V
    y = [ALPHA * x[i] / (1 + (ALPHA - 1) * x[i]) for i in range(N_STAGES)]
    liquid = [L + F if i < FEED_STAGE else L for i in range(N_STAGES)]  # leaving stage i+1 (0-based i)
    dx = [(liquid[1] * x[1] - V * y[0] - B * x[0]) / M]
    for i in range(1, N_STAGES - 1):
        feed = F * Z_F if i == FEED_STAGE - 1 else 0.0
        dx.append((liquid[i + 1] * x[i + 1] + V * y[i - 1] - liquid[i] * x[i] - V * y[i] + feed) / M)
    dx.append((V * y[N_STAGES - 2] - (L + D) * x[N_STAGES - 1]) / M)
    return dx


def column_outputs(t, x, u, d):
    """Top and bottom compositions x_D, x_B (mole fraction)."""
    return [x[N_STAGES - 1], x[0]]


MODEL_METADATA = {
    "name": "distillation_column_lv",
    "description": "Skogestad's column A, LV configuration, 41 compositions; x_D and x_B controlled by L and V.",
    "functions": {"rhs": "column_rhs", "outputs": "column_outputs"},
    "time_unit": "min",
    "states": [{"name": f"x{i + 1}", "unit": "mol/mol", "nominal": X_NOM[i], "lower": 0.0, "upper": 1.0,
                "description": f"liquid mole fraction on stage {i + 1}"} for i in range(N_STAGES)],
    "mvs": [
        {"name": "L", "unit": "kmol/min", "nominal": L_NOM, "bounds": [2.0, 3.4], "description": "reflux flow"},
        {"name": "V", "unit": "kmol/min", "nominal": V_NOM, "bounds": [2.5, 3.9], "description": "boilup"},
    ],
    "cvs": [
        {"name": "xD", "unit": "mol/mol", "nominal": X_NOM[-1], "normalization": {"kind": "nominal_centered", "span": 0.01},
         "description": "distillate composition"},
        {"name": "xB", "unit": "mol/mol", "nominal": X_NOM[0], "normalization": {"kind": "nominal_centered", "span": 0.01},
         "description": "bottoms composition"},
    ],
    "disturbances": [],
}
