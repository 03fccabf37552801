"""Gas preheater: a fixed-volume flow header with electrical heating (the paper's case study).

States (scaled basis): x_s = [m / 503.6267 kg, T / 573.15 K].
MVs (physical):        u = [m_out (kg/s), Q (W)].
Disturbances (source coordinates in [0, 1]): d = [d1, d2] with m_in = 200*d1 kg/s and
                        T_in = 273.15 + 40*d2 K.
Outputs (physical):    y = [P (Pa), T (K)], with P = m R_s T / V.

    dm/dt = m_in - m_out
    dT/dt = (m_in (c_p T_in - c_v T) - m_out R_s T + Q) / (m c_v)
"""

R = 8.314462618            # J/(mol K)
M_METHANE = 0.016          # kg/mol
R_S = R / M_METHANE        # J/(kg K), specific gas constant
V = 150.0                  # m^3
C_P = 2900.0               # J/(kg K)
C_V = C_P - R_S            # J/(kg K)

S_MASS = 503.6267          # kg, state scale (the nominal mass P V / (R_s T))
S_TEMP = 573.15            # K, state scale

P_NOM = 10e5               # Pa
T_NOM = 573.15             # K
M_IN_NOM = 100.0           # kg/s
T_IN_NOM = 293.15          # K
M_OUT_NOM = 100.0          # kg/s
Q_NOM = M_IN_NOM * C_P * (T_NOM - T_IN_NOM)   # W, the heat duty that holds T at nominal
M_NOM = P_NOM * V / (R_S * T_NOM)             # kg, exact nominal mass (S_MASS is its rounding)


def _inlet(d):
    return 200.0 * d[0], 273.15 + 40.0 * d[1]


def gas_tank_ODES(t, x_s, u, d):
    """dx_s/dt in the scaled basis; u = [m_out, Q] physical; d in source coordinates."""
    m = x_s[0] * S_MASS
    T = x_s[1] * S_TEMP
    m_out, Q = u[0], u[1]
    m_in, T_in = _inlet(d)
    dm = m_in - m_out
    dT = (m_in * (C_P * T_in - C_V * T) - m_out * R_S * T + Q) / (m * C_V)
    return [dm / S_MASS, dT / S_TEMP]


def gas_tank_outputs(t, x_s, u, d):
    """[P (Pa), T (K)]."""
    m = x_s[0] * S_MASS
    T = x_s[1] * S_TEMP
    return [m * R_S * T / V, T]


MODEL_METADATA = {
    "name": "gas_preheater",
    "description": "Fixed-volume gas flow header with electrical heating; coupled pressure and temperature.",
    "functions": {"rhs": "gas_tank_ODES", "outputs": "gas_tank_outputs"},
    "time_unit": "s",
    "states": [
        {"name": "m", "unit": "kg", "scale": S_MASS, "nominal": M_NOM, "lower": 0.0,
         "description": "gas mass in the header"},
        {"name": "T_gas", "unit": "K", "scale": S_TEMP, "nominal": T_NOM, "lower": 0.0,
         "description": "gas temperature in the header"},
    ],
    "mvs": [
        {"name": "m_out", "unit": "kg/s", "nominal": M_OUT_NOM, "bounds": [0.0, 300.0],
         "normalization": {"kind": "minmax"}, "description": "outlet mass flow"},
        {"name": "Q", "unit": "W", "nominal": Q_NOM, "bounds": [-2.0e8, 2.0e8],
         "normalization": {"kind": "minmax"}, "description": "heat input"},
    ],
    "cvs": [
        {"name": "P", "unit": "Pa", "nominal": P_NOM,
         "normalization": {"kind": "nominal_centered", "span": 2e5}, "description": "header pressure"},
        {"name": "T", "unit": "K", "nominal": T_NOM,
         "normalization": {"kind": "nominal_centered", "span": 50.0}, "description": "header temperature"},
    ],
    "disturbances": [
        {"name": "m_in", "unit": "kg/s", "nominal": M_IN_NOM, "source_map": {"offset": 0.0, "scale": 200.0},
         "normalization": {"kind": "nominal_centered", "span": 100.0}, "description": "inlet mass flow"},
        {"name": "T_in", "unit": "K", "nominal": T_IN_NOM, "source_map": {"offset": 273.15, "scale": 40.0},
         "normalization": {"kind": "nominal_centered", "span": 20.0}, "description": "inlet temperature"},
    ],
    "constants": {"R_s": R_S, "V": V, "c_p": C_P, "c_v": C_V},
}
