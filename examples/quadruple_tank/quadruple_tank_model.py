"""Quadruple tank (Johansson, IEEE Trans. Control Syst. Technol. 8(3), 2000), minimum-phase setting.

Four tanks; pump 1 feeds tanks 1 and 4, pump 2 feeds tanks 2 and 3 (valve splits gamma1, gamma2);
tanks 3 and 4 drain into tanks 1 and 2. A classic 2x2 with strong interaction.

States: h = [h1, h2, h3, h4] (cm). MVs: pump voltages v = [v1, v2] (V). No measured disturbances.
Outputs: y = [kc*h1, kc*h2] (V).
"""

import numpy as np

A1, A2, A3, A4 = 28.0, 32.0, 28.0, 32.0        # cm^2, tank cross sections
a1, a2, a3, a4 = 0.071, 0.057, 0.071, 0.057    # cm^2, outlet areas
G = 981.0                                       # cm/s^2
K1, K2 = 3.33, 3.35                             # cm^3/(V s), pump gains
KC = 0.50                                       # V/cm, level sensor gain
GAMMA1, GAMMA2 = 0.70, 0.60                     # valve splits (minimum phase: gamma1 + gamma2 > 1)
V1_NOM, V2_NOM = 3.0, 3.0                       # V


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


def quadruple_tank_rhs(t, h, v, d):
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


def quadruple_tank_outputs(t, h, v, d):
    """Measured levels as sensor voltages [y1, y2] (V)."""
    return [KC * h[0], KC * h[1]]


MODEL_METADATA = {
    "name": "quadruple_tank",
    "description": "Johansson's quadruple tank, minimum-phase setting (gamma1=0.70, gamma2=0.60).",
    "functions": {"rhs": "quadruple_tank_rhs", "outputs": "quadruple_tank_outputs"},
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
