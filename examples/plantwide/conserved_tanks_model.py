"""Two interacting tanks closed on themselves: the total volume is conserved (an uncontrollable mode).

Physics: the interacting two-tank system of Seborg, Edgar, Mellichamp & Doyle, *Process Dynamics and
Control* (4th ed., 2016, §6.3, Example 6.4 style: two tanks joined by a bottom pipe, laminar flow
``q12 = k (h1 - h2)``), with the outflow replaced by a pump that returns liquid from tank 2 to tank 1:

    A1 dh1/dt = u - k (h1 - h2)
    A2 dh2/dt = k (h1 - h2) - u

No liquid enters or leaves, so ``A1 h1 + A2 h2`` never changes: its eigenvalue 0 belongs to a mode no
MV moves (the linearization's left eigenvector ``[A1, A2]`` is orthogonal to ``B``). The level of
tank 1 is controlled by the pump; the other mode (``-k (1/A1 + 1/A2)`` = -0.75 per min) is what the
loop acts on. A plain PI stabilizes everything it can reach; the conserved total stays where the
initial inventory put it ("h1 + 2 h2: uncontrollable, eigenvalue 0, left as it is").
"""

A1, A2 = 1.0, 2.0   # m^2, tank cross sections
K = 0.5             # m^2/min, laminar pipe coefficient (m^3/min per m of level difference)
U_NOM = 0.5         # m^3/min, pump flow
H1_NOM = 2.0         # m; h2 follows from the steady state h1 - h2 = U_NOM / K


def tanks_rhs(t, h, u, d):
    """dh/dt (m/min) for levels h (m) and pump flow u (m^3/min)."""
    q12 = K * (h[0] - h[1])
    return [(u[0] - q12) / A1, (q12 - u[0]) / A2]


def tanks_outputs(t, h, u, d):
    """Level of tank 1 (m)."""
    return [h[0]]


H2_NOM = H1_NOM - U_NOM / K

MODEL_METADATA = {
    "name": "conserved_tanks",
    "description": "Two interacting tanks with a return pump: total volume conserved; level of tank 1 controlled.",
    "functions": {"rhs": "tanks_rhs", "outputs": "tanks_outputs"},
    "time_unit": "min",
    "states": [
        {"name": "h1", "unit": "m", "nominal": H1_NOM, "lower": 0.0, "upper": 4.0, "description": "level in tank 1"},
        {"name": "h2", "unit": "m", "nominal": H2_NOM, "lower": 0.0, "upper": 4.0, "description": "level in tank 2"},
    ],
    "mvs": [{"name": "u", "unit": "m^3/min", "nominal": U_NOM, "bounds": [0.0, 1.5], "description": "return pump flow"}],
    "cvs": [{"name": "L1", "unit": "m", "nominal": H1_NOM, "normalization": {"kind": "nominal_centered", "span": 0.5},
             "description": "level of tank 1"}],
    "disturbances": [],
}
