"""The isothermal Van de Vusse reactor near its yield maximum: a set-point step up cannot be held.

Physics: Van de Vusse, *Chem. Eng. Sci.* 19 (1964) 994; the isothermal CSTR benchmark of Sistu &
Bequette (*Chem. Eng. Sci.* 46, 1991) and Kravaris & Daoutidis (*Comput. Chem. Eng.* 14, 1990):
A -> B -> C, 2 A -> D, with ``k1 = 50 1/h``, ``k2 = 100 1/h``, ``k3 = 10 L/(mol h)``,
``C_Af = 10 mol/L``:

    dC_A/dt = D (C_Af - C_A) - k1 C_A - k3 C_A^2
    dC_B/dt = -D C_B + k1 C_A - k2 C_B

The dilution rate ``D = F/V`` is the MV, ``C_B`` the controlled product concentration. The
steady-state ``C_B(D)`` has a maximum (1.2660 mol/L at ``D = 77.5 1/h``): the operating point here,
``D = 70 1/h`` (``C_B = 1.2634 mol/L``), lies just below it, so the steady-state gain is small and a
set-point *increase* of the scenario's default size (0.1 normalized = 0.005 mol/L) asks for more
product than the reactor can make at any dilution rate. The design checks that before any
simulation, steps up by what can be held (or steps the other way) and says so.
"""

import math

K1, K2, K3, CAF = 50.0, 100.0, 10.0, 10.0
D_NOM = 70.0


def vdv_rhs(t, x, u, d):
    """[dC_A/dt, dC_B/dt] (mol/L/h) for x = [C_A, C_B], u = [D] (1/h)."""
    return [u[0] * (CAF - x[0]) - K1 * x[0] - K3 * x[0] ** 2, -u[0] * x[1] + K1 * x[0] - K2 * x[1]]


def vdv_outputs(t, x, u, d):
    """Product concentration C_B (mol/L)."""
    return [x[1]]


def _steady_state(dilution):
    b = dilution + K1
    ca = (-b + math.sqrt(b * b + 4 * K3 * dilution * CAF)) / (2 * K3)
    return ca, K1 * ca / (dilution + K2)


CA_NOM, CB_NOM = _steady_state(D_NOM)

MODEL_METADATA = {
    "name": "van_de_vusse",
    "description": "Isothermal Van de Vusse CSTR just below its yield maximum; dilution rate controls C_B.",
    "functions": {"rhs": "vdv_rhs", "outputs": "vdv_outputs"},
    "time_unit": "h",
    "states": [
        {"name": "C_A", "unit": "mol/L", "nominal": CA_NOM, "lower": 0.0, "upper": 10.0, "description": "concentration of A"},
        {"name": "C_B", "unit": "mol/L", "nominal": CB_NOM, "lower": 0.0, "upper": 10.0, "description": "concentration of B"},
    ],
    "mvs": [{"name": "D", "unit": "1/h", "nominal": D_NOM, "bounds": [20.0, 150.0], "description": "dilution rate F/V"}],
    "cvs": [{"name": "C_B_out", "unit": "mol/L", "nominal": CB_NOM,
             "normalization": {"kind": "nominal_centered", "span": 0.05}, "description": "product concentration"}],
    "disturbances": [],
}
