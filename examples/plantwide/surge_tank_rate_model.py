"""A surge tank whose MV is a valve *rate*: two poles at the origin (a double integrator).

Physics: a surge tank of cross section ``A`` with a free inflow ``q_in`` (a measured disturbance)
and an outflow set by a pumped line whose control valve is driven by a positioner that integrates
its command (the valve's stroking rate is the MV, as with a motor-operated valve): Seborg, Edgar,
Mellichamp & Doyle, *Process Dynamics and Control* (4th ed., 2016), §5.3 (liquid-storage
integrating processes) and §9.2 (valve actuators). With a pump the outflow does not depend on the
level:

    A dh/dt = q_in - c v          (level h, m; c v: outflow, m^3/min)
      dv/dt = w                   (valve opening v, 0..1; w: opening rate, 1/min, the MV)

so ``h(s) / w(s) = -c / (A s^2)``: two poles at the origin. A PI controller adds one more pole at
the origin and one zero, which cannot make the loop stable (the closed-loop polynomial
``A s^3 + c Kp s + c Ki`` has no ``s^2`` term); derivative action is needed.
"""

AREA = 2.0         # m^2
C_VALVE = 1.0      # m^3/min at full opening
Q_IN_NOM = 0.5     # m^3/min
V_NOM = Q_IN_NOM / C_VALVE
H_NOM = 1.5        # m


def surge_rhs(t, x, u, d):
    """[dh/dt (m/min), dv/dt (1/min)] for x = [h, v], u = [w], d = [q_in]."""
    return [(d[0] - C_VALVE * x[1]) / AREA, u[0]]


def surge_outputs(t, x, u, d):
    """Level (m)."""
    return [x[0]]


MODEL_METADATA = {
    "name": "surge_tank_rate",
    "description": "Surge tank, outflow valve moved by its opening rate: a double integrator from the MV to the level.",
    "functions": {"rhs": "surge_rhs", "outputs": "surge_outputs"},
    "time_unit": "min",
    "states": [
        {"name": "h", "unit": "m", "nominal": H_NOM, "lower": 0.0, "upper": 3.0, "description": "level"},
        {"name": "v", "unit": "-", "nominal": V_NOM, "lower": 0.0, "upper": 1.0, "description": "valve opening"},
    ],
    "mvs": [{"name": "w", "unit": "1/min", "nominal": 0.0, "bounds": [-0.2, 0.2],
             "normalization": {"kind": "nominal_centered", "span": 0.2}, "description": "valve opening rate"}],
    "cvs": [{"name": "L", "unit": "m", "nominal": H_NOM, "normalization": {"kind": "nominal_centered", "span": 0.5},
             "description": "tank level"}],
    "disturbances": [{"name": "q_in", "unit": "m^3/min", "nominal": Q_IN_NOM, "bounds": [0.3, 0.7],
                      "normalization": {"kind": "nominal_centered", "span": 0.2}, "description": "inflow"}],
}
