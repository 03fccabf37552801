"""Quadruple tank in its non-minimum-phase setting (Johansson, IEEE Trans. Control Syst. Technol. 8(3), 2000).

Physics: four tanks; pump 1 feeds tank 1 (fraction gamma1) and tank 4 (1 - gamma1), pump 2 feeds
tank 2 (gamma2) and tank 3 (1 - gamma2); tanks 3 and 4 drain into tanks 1 and 2, and every tank
drains through an orifice (Torricelli, ``a sqrt(2 g h)``):

    A1 dh1/dt = -a1 sqrt(2 g h1) + a3 sqrt(2 g h3) + gamma1 k1 v1
    A2 dh2/dt = -a2 sqrt(2 g h2) + a4 sqrt(2 g h4) + gamma2 k2 v2
    A3 dh3/dt = -a3 sqrt(2 g h3) + (1 - gamma2) k2 v2
    A4 dh4/dt = -a4 sqrt(2 g h4) + (1 - gamma1) k1 v1

Parameters are Johansson's operating point P- (Table I and II of the paper): A1 = A3 = 28 cm²,
A2 = A4 = 32 cm², a1 = a3 = 0.071 cm², a2 = a4 = 0.057 cm², kc = 0.5 V/cm, g = 981 cm/s²,
k1 = 3.14, k2 = 3.29 cm³/(V s), gamma1 = 0.43, gamma2 = 0.34, v1 = v2 = 3.15 V.

With gamma1 + gamma2 < 1 most of each pump's water goes to the *other* side's upper tank, and the
multivariable plant has a zero in the right half plane (Johansson: z = +0.0133 1/s here): a step
on either pump first moves the level on its own side, then the other one more.

Expected pairing: y1 <-> v2 and y2 <-> v1 (off-diagonal). The steady-state relative gain of the
diagonal is gamma1 gamma2 / (gamma1 + gamma2 - 1) = -0.64 < 0, so the diagonal pairing would put
both loops on negative relative gains; the off-diagonal relative gains are 1.64. The closed loop
must stay slower than the right-half-plane zero allows (about 1/z = 75 s).
"""

import numpy as np

A1, A2, A3, A4 = 28.0, 32.0, 28.0, 32.0        # cm^2
a1, a2, a3, a4 = 0.071, 0.057, 0.071, 0.057    # cm^2
G = 981.0                                       # cm/s^2
K1, K2 = 3.14, 3.29                             # cm^3/(V s)
KC = 0.50                                       # V/cm
GAMMA1, GAMMA2 = 0.43, 0.34                     # non-minimum phase: gamma1 + gamma2 < 1
V1_NOM, V2_NOM = 3.15, 3.15                     # V


def _steady_state(v1, v2):
    """Closed-form steady-state levels (cm) at constant pump voltages."""
    q3 = (1 - GAMMA2) * K2 * v2
    q4 = (1 - GAMMA1) * K1 * v1
    h3 = (q3 / a3) ** 2 / (2 * G)
    h4 = (q4 / a4) ** 2 / (2 * G)
    h1 = ((q3 + GAMMA1 * K1 * v1) / a1) ** 2 / (2 * G)
    h2 = ((q4 + GAMMA2 * K2 * v2) / a2) ** 2 / (2 * G)
    return h1, h2, h3, h4


H_NOM = _steady_state(V1_NOM, V2_NOM)


def quadruple_tank_nmp_rhs(t, h, v, d):
    """dh/dt (cm/s); d is empty (no measured disturbances)."""
    o1 = a1 * np.sqrt(2 * G * h[0])
    o2 = a2 * np.sqrt(2 * G * h[1])
    o3 = a3 * np.sqrt(2 * G * h[2])
    o4 = a4 * np.sqrt(2 * G * h[3])
    return [
        (-o1 + o3 + GAMMA1 * K1 * v[0]) / A1,
        (-o2 + o4 + GAMMA2 * K2 * v[1]) / A2,
        (-o3 + (1 - GAMMA2) * K2 * v[1]) / A3,
        (-o4 + (1 - GAMMA1) * K1 * v[0]) / A4,
    ]


def quadruple_tank_nmp_outputs(t, h, v, d):
    """Measured levels as sensor voltages [y1, y2] (V)."""
    return [KC * h[0], KC * h[1]]


MODEL_METADATA = {
    "name": "quadruple_tank_nmp",
    "description": "Johansson's quadruple tank, non-minimum-phase setting P- (gamma1=0.43, gamma2=0.34).",
    "functions": {"rhs": "quadruple_tank_nmp_rhs", "outputs": "quadruple_tank_nmp_outputs"},
    "time_unit": "s",
    "states": [
        {"name": f"h{i + 1}", "unit": "cm", "scale": 1.0, "nominal": H_NOM[i], "lower": 0.0, "upper": 50.0,
         "description": f"level in tank {i + 1}"}
        for i in range(4)
    ],
    "mvs": [
        {"name": "v1", "unit": "V", "nominal": V1_NOM, "bounds": [0.0, 10.0], "description": "pump 1 voltage"},
        {"name": "v2", "unit": "V", "nominal": V2_NOM, "bounds": [0.0, 10.0], "description": "pump 2 voltage"},
    ],
    "cvs": [
        {"name": "y1", "unit": "V", "nominal": KC * H_NOM[0],
         "normalization": {"kind": "nominal_centered", "span": 2.0}, "description": "level sensor, tank 1"},
        {"name": "y2", "unit": "V", "nominal": KC * H_NOM[1],
         "normalization": {"kind": "nominal_centered", "span": 2.0}, "description": "level sensor, tank 2"},
    ],
    "disturbances": [],
    "constants": {"A1": A1, "A2": A2, "A3": A3, "A4": A4, "a1": a1, "a2": a2, "a3": a3, "a4": a4,
                  "g": G, "k1": K1, "k2": K2, "kc": KC, "gamma1": GAMMA1, "gamma2": GAMMA2},
}
