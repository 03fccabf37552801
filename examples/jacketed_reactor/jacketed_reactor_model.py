"""A jacketed exothermic CSTR cooled by a coolant flow, for cascade control (1 CV, 1 MV, 2 disturbances).

Physics: the non-isothermal CSTR with a cooling jacket of Seborg, Edgar, Mellichamp & Doyle, *Process
Dynamics and Control* (4th ed., Wiley 2016), sec. 2.4.6 (eqs. 2-66 to 2-68, first-order reaction
``A -> B``, Arrhenius rate, jacket energy balance with the coolant flow as the input), and the cascade
of its reactor temperature onto the jacket temperature in sec. 16.1 (Fig. 16.4)::

    dC_A/dt = F/V (C_A0 - C_A) - k(T) C_A
    dT/dt   = F/V (T_0 - T) + (-dH)/(rho c_p) k(T) C_A - UA/(rho c_p V) (T - T_j)
    dT_j/dt = F_j/V_j (T_j0 - T_j) + UA/(rho_j c_pj V_j) (T - T_j)
    k(T)    = k_350 exp(-E/R (1/T - 1/350 K))

The reactor holds V = 1 m3 fed at F = 0.1 m3/min (residence time 10 min) with C_A0 = 2 kmol/m3 at
T_0 = 350 K; the jacket holds V_j = 0.05 m3 of coolant fed at F_j = 0.04 m3/min (the MV, 0..0.08) and
T_j0 = 300 K. At nominal T = 350.36 K, T_j = 330.71 K and C_A = 0.988 kmol/m3. The jacket responds in
about half a minute, the reactor in about eight: the coolant flow moves T only through T_j.

Measurements: the reactor temperature ``T_reactor`` (the CV) and the jacket outlet temperature
``T_jacket``, which is measured but not controlled in its own right: ``control.monitored_cvs`` lists
it, so the design gives it no loop, step or share of the objective, and keeps it as a secondary
measurement that an inner (cascade) loop may close on. Disturbances: the coolant inlet
temperature ``T_j0``, which no instrument reports (``"measured": False``: no feedforward can use it;
the one a cascade is for: it enters the jacket, where the inner loop corrects it before the reactor
sees it), and the measured feed temperature ``T_0`` (which enters the reactor itself).

Expected structure: a cascade, ``T_reactor`` -> set-point of ``T_jacket`` -> ``F_j``.
"""

import numpy as np

V_M3 = 1.0             # reactor volume
F_M3_MIN = 0.1         # feed flow
CA0_KMOL_M3 = 2.0      # feed concentration
K350_PER_MIN = 0.1     # rate constant at 350 K
E_OVER_R_K = 8000.0    # activation energy / gas constant
DH_KJ_KMOL = -5.0e4    # heat of reaction (exothermic)
RHO_CP_KJ_M3K = 4000.0  # reactor and coolant volumetric heat capacity
UA_KJ_MINK = 250.0     # jacket heat-transfer coefficient x area
VJ_M3 = 0.05           # jacket volume
T0_NOM_K = 350.0       # feed temperature
TJ0_NOM_K = 300.0      # coolant inlet temperature
FJ_NOM_M3_MIN = 0.04   # coolant flow
# The nominal steady state at F_j = 0.04 m3/min (solved to 1e-12).
CA_NOM, T_NOM, TJ_NOM = 0.98810742260135, 350.364606782683, 330.710126087002


def jacketed_reactor_rhs(t, x, u, d):
    """[dC_A/dt (kmol/m3/min), dT/dt (K/min), dT_j/dt (K/min)]; u = [F_j], d = [T_j0, T_0]."""
    c_a, temp, temp_j = x[0], x[1], x[2]
    rate = K350_PER_MIN * np.exp(-E_OVER_R_K * (1.0 / temp - 1.0 / 350.0)) * c_a
    transfer = UA_KJ_MINK * (temp - temp_j)
    return [F_M3_MIN / V_M3 * (CA0_KMOL_M3 - c_a) - rate,
            F_M3_MIN / V_M3 * (d[1] - temp) + (-DH_KJ_KMOL) / RHO_CP_KJ_M3K * rate - transfer / (RHO_CP_KJ_M3K * V_M3),
            u[0] / VJ_M3 * (d[0] - temp_j) + transfer / (RHO_CP_KJ_M3K * VJ_M3)]


def jacketed_reactor_outputs(t, x, u, d):
    """[reactor temperature (K), jacket outlet temperature (K)]."""
    return [x[1], x[2]]


MODEL_METADATA = {
    "name": "jacketed_reactor",
    "description": "Jacketed exothermic CSTR (Seborg et al. sec. 2.4.6, 16.1): coolant flow the MV, reactor "
                   "temperature the CV, jacket temperature a secondary measurement; for cascade control.",
    "functions": {"rhs": "jacketed_reactor_rhs", "outputs": "jacketed_reactor_outputs"},
    "time_unit": "min",
    "states": [
        {"name": "C_A", "unit": "kmol/m3", "nominal": CA_NOM, "lower": 0.0, "upper": CA0_KMOL_M3,
         "description": "concentration of A"},
        {"name": "T", "unit": "K", "nominal": T_NOM, "lower": 250.0, "upper": 500.0, "description": "reactor temperature"},
        {"name": "T_j", "unit": "K", "nominal": TJ_NOM, "lower": 250.0, "upper": 450.0, "description": "jacket temperature"},
    ],
    "mvs": [{"name": "F_j", "unit": "m3/min", "nominal": FJ_NOM_M3_MIN, "bounds": [0.0, 0.08],
             "description": "coolant flow"}],
    "cvs": [
        {"name": "T_reactor", "unit": "K", "nominal": T_NOM, "normalization": {"kind": "nominal_centered", "span": 5.0},
         "description": "reactor temperature"},
        {"name": "T_jacket", "unit": "K", "nominal": TJ_NOM, "normalization": {"kind": "nominal_centered", "span": 5.0},
         "description": "jacket outlet temperature (measured, not controlled: the cascade's inner measurement)"},
    ],
    "disturbances": [
        {"name": "T_j0", "unit": "K", "nominal": TJ0_NOM_K, "bounds": [280.0, 320.0], "measured": False,
         "normalization": {"kind": "minmax"},
         "description": "coolant inlet temperature (not measured: the utility's supply)"},
        {"name": "T_0", "unit": "K", "nominal": T0_NOM_K, "bounds": [330.0, 370.0],
         "normalization": {"kind": "minmax"}, "description": "feed temperature"},
    ],
    "control": {"monitored_cvs": ["T_jacket"]},
}
