"""A 1x1 integrating tank with a tight level guard, for tests where some gains must fail.

dh/dt = (q_in - q_out) / A with A = 1 m^2; MV q_out in [0, 2] m^3/s; measured disturbance q_in.
The level must stay inside [0.8, 1.3] m (the guard). Normalized: y_n = 1/2 + (h - 1)/2, so a +0.1
set-point step asks for h = 1.2 m. The discrete P loop goes unstable for Kp > 8 (dt = 0.25 s), and
its bang-bang oscillation then leaves the guard band: a failed run, not an exception.
"""

AREA = 1.0


def tank_rhs(t, x, u, d):
    return [(d[0] - u[0]) / AREA]


def tank_outputs(t, x, u, d):
    return [x[0]]


MODEL_METADATA = {
    "name": "fragile_tank",
    "functions": {"rhs": "tank_rhs", "outputs": "tank_outputs"},
    "states": [{"name": "h", "unit": "m", "nominal": 1.0, "lower": 0.8, "upper": 1.3}],
    "mvs": [{"name": "q_out", "unit": "m3/s", "nominal": 1.0, "bounds": [0.0, 2.0]}],
    "cvs": [{"name": "level", "unit": "m", "nominal": 1.0, "normalization": {"kind": "nominal_centered", "span": 1.0}}],
    "disturbances": [{"name": "q_in", "unit": "m3/s", "nominal": 1.0, "bounds": [0.0, 2.0],
                      "normalization": {"kind": "nominal_centered", "span": 0.5}}],
}
