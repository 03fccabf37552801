"""A stirred-tank heater with a slow steam valve and a fast, small electric trim heater (1 CV, 2 MVs).

Physics: the stirred-tank heating process of Seborg, Edgar, Mellichamp & Doyle, *Process Dynamics and
Control* (4th ed., Wiley 2016), sec. 2.4.1 (eq. 2-36, ``V rho C dT/dt = w C (Ti - T) + Q``), with
the heat ``Q`` from two sources, as in the valve-position (mid-ranging) examples of Shinskey,
*Process Control Systems* (4th ed., McGraw-Hill 1996), sec. 8 ("valve-position control": a small fast
handle trimmed back to mid-range by a large slow one):

    m C dT/dt    = w C (Ti - T) + Q_s + Q_e
    tau_v dx/dt  = u_s - x                 (steam valve stem: a pneumatic positioner, tau_v = 2 min)
    tau_c dQ_s/dt = Q_max x - Q_s           (steam coil: condensation and wall heat-up, tau_c = 5 min)

``u_s`` is the steam valve's command (fraction open, 0..1: the handle with the range, slow through
the valve and the coil), ``Q_e`` the electric trim heater's power (kJ/min, 0..720: fast, acting at
once, but a tenth of the duty; it can move T by only about +-1.7 K at steady state around its
mid-range). The tank holds m = 500 kg of water (C = 4.18 kJ/(kg K)) fed at w = 50 kg/min (residence
time 10 min) at Ti = 20 degC (a measured disturbance); T = 60 degC at nominal, where the steam valve
is half open (Q_s = 8000 kJ/min) and the trim heater at mid-range (360 kJ/min).

Expected structure: the trim heater holds T tightly but cannot hold it alone (set-point changes or
feed-temperature drops beyond its range saturate it); the steam valve alone is slow (two lags in
series with the tank). Mid-ranging: T <- trim heater, and a slow valve-position loop moves the steam
valve until the trim heater is back at mid-range.
"""

M_KG = 500.0          # kg of water in the tank
C_KJ = 4.18           # kJ/(kg K)
W_KG_MIN = 50.0       # kg/min feed
TAU_VALVE_MIN = 2.0   # min, steam valve positioner
TAU_COIL_MIN = 5.0    # min, steam coil
Q_STEAM_MAX = 16000.0  # kJ/min at a fully open valve
Q_TRIM_MAX = 720.0    # kJ/min (12 kW)
T_IN_NOM = 20.0       # degC
Q_TRIM_NOM = 0.5 * Q_TRIM_MAX
U_STEAM_NOM = 0.5
T_NOM = T_IN_NOM + (Q_STEAM_MAX * U_STEAM_NOM + Q_TRIM_NOM) / (W_KG_MIN * C_KJ)


def trim_heater_rhs(t, x, u, d):
    """[dT/dt (K/min), dx_valve/dt (1/min), dQ_s/dt (kJ/min^2)]; u = [Q_e, u_s], d = [T_in]."""
    T, valve, q_steam = x[0], x[1], x[2]
    q_trim, u_steam = u[0], u[1]
    return [(W_KG_MIN * C_KJ * (d[0] - T) + q_steam + q_trim) / (M_KG * C_KJ),
            (u_steam - valve) / TAU_VALVE_MIN,
            (Q_STEAM_MAX * valve - q_steam) / TAU_COIL_MIN]


def trim_heater_outputs(t, x, u, d):
    """The tank temperature T (degC)."""
    return [x[0]]


MODEL_METADATA = {
    "name": "trim_heater",
    "description": "Stirred-tank heater: slow steam valve with the range, fast small electric trim heater "
                   "(Seborg et al. sec. 2.4.1; Shinskey sec. 8); 1 CV, 2 MVs, for mid-ranging.",
    "functions": {"rhs": "trim_heater_rhs", "outputs": "trim_heater_outputs"},
    "time_unit": "min",
    "states": [
        {"name": "T", "unit": "degC", "nominal": T_NOM, "lower": 0.0, "upper": 100.0, "description": "tank temperature"},
        {"name": "valve", "unit": "1", "nominal": U_STEAM_NOM, "lower": 0.0, "upper": 1.0,
         "description": "steam valve stem position"},
        {"name": "Q_steam", "unit": "kJ/min", "nominal": Q_STEAM_MAX * U_STEAM_NOM, "lower": 0.0,
         "upper": Q_STEAM_MAX, "description": "heat from the steam coil"},
    ],
    "mvs": [
        {"name": "Q_trim", "unit": "kJ/min", "nominal": Q_TRIM_NOM, "bounds": [0.0, Q_TRIM_MAX],
         "description": "electric trim heater power (fast, a tenth of the duty)"},
        {"name": "u_steam", "unit": "1", "nominal": U_STEAM_NOM, "bounds": [0.0, 1.0],
         "description": "steam valve command (slow, the range)"},
    ],
    "cvs": [
        {"name": "T_tank", "unit": "degC", "nominal": T_NOM, "normalization": {"kind": "nominal_centered", "span": 5.0},
         "description": "tank temperature"},
    ],
    "disturbances": [
        {"name": "T_in", "unit": "degC", "nominal": T_IN_NOM, "bounds": [0.0, 40.0],
         "normalization": {"kind": "nominal_centered", "span": 10.0}, "description": "feed temperature"},
    ],
    "constants": {"m": M_KG, "C": C_KJ, "w": W_KG_MIN},
}
