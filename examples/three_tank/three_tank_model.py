"""Three coupled tanks, three pumps, three levels: a 3x3 plant (Amira DTS200 three-tank benchmark).

Physics: three cylindrical tanks in a row, tank 1 - tank 2 - tank 3, joined by pipes at the bottom;
pump i feeds tank i, and every tank also drains through its own outlet valve. Flows follow
Torricelli's law, ``q = az S sqrt(2 g Δh)``:

    A dh1/dt = q1 - q12 - qo1
    A dh2/dt = q2 + q12 - q23 - qo2
    A dh3/dt = q3 + q23 - qo3,   q12 = az12 S sqrt(2 g (h1 - h2)), qoi = azi S sqrt(2 g hi)

Parameters are those of the DTS200 laboratory benchmark (Amira GmbH, *DTS200 Three-Tank System*
manual, 1994; used e.g. by Heiming & Lunze, ECC 1999, and in the fault-diagnosis literature):
tank cross section A = 0.0154 m², pipe and valve cross section S = 5e-5 m², outflow coefficients
az12 = 0.5, az23 = 0.5, az1 = 0.45, az2 = 0.6, az3 = 0.45, pump capacity 1e-4 m³/s each,
tank height 0.62 m. The DTS200 has two pumps and one outlet; this model gives every tank a pump and
an outlet so that three levels can be set independently. At the nominal pump flows the levels are
about 0.46, 0.36 and 0.27 m (h1 > h2 > h3, so each pipe flows one way and the model is smooth).

Expected pairing: h_i <-> q_i (diagonal). Each pump feeds its own tank; the pipes couple
neighbouring tanks with a lag, so the steady-state RGA is diagonally dominant (relative gains of
about 1.2-1.6 on the diagonal, the off-diagonal ones smaller or negative).
"""

import numpy as np
from scipy.optimize import fsolve

from autoctl.plant.symbolic_math import fmax, sqrt

A = 0.0154          # m^2
S = 5e-5            # m^2
G = 9.81            # m/s^2
AZ12, AZ23 = 0.5, 0.5
AZ1, AZ2, AZ3 = 0.45, 0.6, 0.45
Q_NOM = (6.0e-5, 3.0e-5, 2.5e-5)   # m^3/s, nominal pump flows


def three_tank_rhs(t, h, q, d):
    """dh/dt (m/s) for levels h (m) and pump flows q (m^3/s)."""
    q12 = AZ12 * S * sqrt(2 * G * fmax(h[0] - h[1], 0.0))
    q23 = AZ23 * S * sqrt(2 * G * fmax(h[1] - h[2], 0.0))
    qo1 = AZ1 * S * sqrt(2 * G * fmax(h[0], 0.0))
    qo2 = AZ2 * S * sqrt(2 * G * fmax(h[1], 0.0))
    qo3 = AZ3 * S * sqrt(2 * G * fmax(h[2], 0.0))
    return [(q[0] - q12 - qo1) / A, (q[1] + q12 - q23 - qo2) / A, (q[2] + q23 - qo3) / A]


def three_tank_outputs(t, h, q, d):
    """Levels [h1, h2, h3] (m)."""
    return [h[0], h[1], h[2]]


def _steady_state():
    sol = fsolve(lambda h: np.array(three_tank_rhs(0.0, h, Q_NOM, [])) * A, [0.5, 0.35, 0.25], xtol=1e-13)
    return [float(v) for v in sol]


H_NOM = _steady_state()

MODEL_METADATA = {
    "name": "three_tank",
    "description": "Three coupled tanks with three pumps and three outlets (DTS200 parameters); 3x3 level control.",
    "functions": {"rhs": "three_tank_rhs", "outputs": "three_tank_outputs"},
    "time_unit": "s",
    "states": [
        {"name": f"h{i + 1}", "unit": "m", "nominal": H_NOM[i], "lower": 0.0, "upper": 0.62,
         "description": f"level in tank {i + 1}"} for i in range(3)
    ],
    "mvs": [
        {"name": f"q{i + 1}", "unit": "m^3/s", "nominal": Q_NOM[i], "bounds": [0.0, 1.0e-4],
         "description": f"pump {i + 1} flow"} for i in range(3)
    ],
    "cvs": [
        {"name": f"L{i + 1}", "unit": "m", "nominal": H_NOM[i], "normalization": {"kind": "nominal_centered", "span": 0.1},
         "description": f"level of tank {i + 1}"} for i in range(3)
    ],
    "disturbances": [],
    "constants": {"A": A, "S": S, "g": G},
}
