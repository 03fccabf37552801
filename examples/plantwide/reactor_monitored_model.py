"""The exothermic CSTR of ``reactor_four_inputs_model.py`` with one MV and two measured outputs.

Physics and parameters: Seborg, Edgar, Mellichamp & Doyle, *Process Dynamics and Control* (4th ed.,
2016, Example 2.5), as in ``reactor_four_inputs_model.py`` (copied: a model file is loaded on its own). Only the coolant temperature is
manipulated; the outlet concentration and the reactor temperature are both measured. One MV can hold
one CV: ``MODEL_METADATA["control"]["monitored_cvs"]`` marks the temperature as monitored (measured
and reported, not controlled), so the concentration gets the loop. Without the mark, autoctl chooses
the CV to control from the linearization and says which and why.
"""

import math

from scipy.optimize import fsolve

from autoctl.plant.symbolic_math import exp

V, RHO, CP = 100.0, 1000.0, 0.239
K0, E_R, DH, UA = 7.2e10, 8750.0, -5.0e4, 5.0e4
U_NOM = (100.0, 1.0, 350.0, 300.0)   # q [L/min], C_Af [mol/L], T_f [K], T_c [K]


def _rhs4(t, x, u, d):
    """[dC_A/dt (mol/L/min), dT/dt (K/min)] for x = [C_A, T], u = [q, C_Af, T_f, T_c]."""
    q, caf, tf, tc = u[0], u[1], u[2], u[3]
    r = K0 * exp(-E_R / x[1]) * x[0]
    return [q / V * (caf - x[0]) - r,
            q / V * (tf - x[1]) + (-DH) / (RHO * CP) * r + UA / (V * RHO * CP) * (tc - x[1])]


def _steady_state():
    def f(x):
        ca, temp = x
        r = K0 * math.exp(-E_R / temp) * ca
        return [U_NOM[0] / V * (U_NOM[1] - ca) - r,
                U_NOM[0] / V * (U_NOM[2] - temp) + (-DH) / (RHO * CP) * r + UA / (V * RHO * CP) * (U_NOM[3] - temp)]
    return [float(v) for v in fsolve(f, [0.9, 325.0], xtol=1e-13)]


CA_NOM, T_NOM = _steady_state()

def reactor_rhs(t, x, u, d):
    """The four-input reactor with feed flow, feed concentration and feed temperature at nominal."""
    return _rhs4(t, x, [U_NOM[0], U_NOM[1], U_NOM[2], u[0]], d)


def reactor_outputs(t, x, u, d):
    """[outlet concentration (mol/L), reactor temperature (K)]."""
    return [x[0], x[1]]




MODEL_METADATA = {
    "name": "reactor_monitored",
    "description": "Exothermic CSTR (Seborg et al.), coolant temperature the only MV; temperature monitored.",
    "functions": {"rhs": "reactor_rhs", "outputs": "reactor_outputs"},
    "time_unit": "min",
    "states": [
        {"name": "C_A", "unit": "mol/L", "nominal": CA_NOM, "lower": 0.0, "upper": 2.0, "description": "concentration of A"},
        {"name": "T", "unit": "K", "nominal": T_NOM, "lower": 250.0, "upper": 500.0, "description": "reactor temperature"},
    ],
    "mvs": [{"name": "T_c", "unit": "K", "nominal": U_NOM[3], "bounds": [280.0, 320.0], "description": "coolant temperature"}],
    "cvs": [
        {"name": "C_A_out", "unit": "mol/L", "nominal": CA_NOM, "normalization": {"kind": "nominal_centered", "span": 0.1},
         "description": "outlet concentration"},
        {"name": "T_out", "unit": "K", "nominal": T_NOM, "normalization": {"kind": "nominal_centered", "span": 5.0},
         "description": "reactor temperature"},
    ],
    "disturbances": [],
    "control": {"monitored_cvs": ["T_out"]},
}
