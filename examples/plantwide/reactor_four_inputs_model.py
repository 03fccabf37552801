"""A non-isothermal CSTR with four MVs and one controlled concentration (input selection).

Physics: the exothermic first-order CSTR A -> B of Seborg, Edgar, Mellichamp & Doyle, *Process
Dynamics and Control* (4th ed., 2016, Example 2.5 / §2.4.6; the parameter set also used by
Hedengren's APMonitor CSTR benchmark): ``V = 100 L``, ``rho = 1000 g/L``, ``Cp = 0.239 J/(g K)``,
``k0 = 7.2e10 1/min``, ``E/R = 8750 K``, ``-dH = 5e4 J/mol``, ``UA = 5e4 J/(min K)``,

    dC_A/dt = q/V (C_Af - C_A) - k0 exp(-E/(R T)) C_A
    dT/dt   = q/V (T_f - T) + (-dH)/(rho Cp) k0 exp(-E/(R T)) C_A + UA/(V rho Cp) (T_c - T)

at the lower (stable) steady state for ``q = 100 L/min``, ``C_Af = 1 mol/L``, ``T_f = 350 K``,
``T_c = 300 K`` (``C_A`` about 0.877 mol/L, ``T`` about 324.5 K). All four inputs are MVs, only the
outlet concentration is controlled: one MV must be chosen to control it, the other three stay at
their nominal values. The feed concentration has the largest direct effect but little room (its
bounds are tight around the nominal: a supply limit), which the selection must weigh.
"""

import math

from scipy.optimize import fsolve

from autoctl.plant.symbolic_math import exp

V, RHO, CP = 100.0, 1000.0, 0.239
K0, E_R, DH, UA = 7.2e10, 8750.0, -5.0e4, 5.0e4
U_NOM = (100.0, 1.0, 350.0, 300.0)   # q [L/min], C_Af [mol/L], T_f [K], T_c [K]


def reactor_rhs(t, x, u, d):
    """[dC_A/dt (mol/L/min), dT/dt (K/min)] for x = [C_A, T], u = [q, C_Af, T_f, T_c]."""
    q, caf, tf, tc = u[0], u[1], u[2], u[3]
    r = K0 * exp(-E_R / x[1]) * x[0]
    return [q / V * (caf - x[0]) - r,
            q / V * (tf - x[1]) + (-DH) / (RHO * CP) * r + UA / (V * RHO * CP) * (tc - x[1])]


def reactor_outputs(t, x, u, d):
    """Outlet concentration (mol/L)."""
    return [x[0]]


def _steady_state():
    def f(x):
        ca, temp = x
        r = K0 * math.exp(-E_R / temp) * ca
        return [U_NOM[0] / V * (U_NOM[1] - ca) - r,
                U_NOM[0] / V * (U_NOM[2] - temp) + (-DH) / (RHO * CP) * r + UA / (V * RHO * CP) * (U_NOM[3] - temp)]
    return [float(v) for v in fsolve(f, [0.9, 325.0], xtol=1e-13)]


CA_NOM, T_NOM = _steady_state()

MODEL_METADATA = {
    "name": "reactor_four_inputs",
    "description": "Exothermic CSTR (Seborg et al.), four MVs, outlet concentration controlled: input selection.",
    "functions": {"rhs": "reactor_rhs", "outputs": "reactor_outputs"},
    "time_unit": "min",
    "states": [
        {"name": "C_A", "unit": "mol/L", "nominal": CA_NOM, "lower": 0.0, "upper": 2.0, "description": "concentration of A"},
        {"name": "T", "unit": "K", "nominal": T_NOM, "lower": 250.0, "upper": 500.0, "description": "reactor temperature"},
    ],
    "mvs": [
        {"name": "q", "unit": "L/min", "nominal": U_NOM[0], "bounds": [50.0, 150.0], "description": "feed flow"},
        {"name": "C_Af", "unit": "mol/L", "nominal": U_NOM[1], "bounds": [0.95, 1.05], "description": "feed concentration (supply-limited)"},
        {"name": "T_f", "unit": "K", "nominal": U_NOM[2], "bounds": [330.0, 370.0], "description": "feed temperature"},
        {"name": "T_c", "unit": "K", "nominal": U_NOM[3], "bounds": [280.0, 320.0], "description": "coolant temperature"},
    ],
    "cvs": [{"name": "C_A_out", "unit": "mol/L", "nominal": CA_NOM,
             "normalization": {"kind": "nominal_centered", "span": 0.1}, "description": "outlet concentration"}],
    "disturbances": [],
}
