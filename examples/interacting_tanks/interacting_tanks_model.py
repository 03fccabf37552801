"""Two interacting tanks, a feed into each: a strongly interacting 2x2 level plant (RGA 2.25).

Physics: the interacting two-tank system of the process-control textbooks (Seborg, Edgar,
Mellichamp & Doyle, *Process Dynamics and Control*, the two tanks in series joined by a line at the
bottom, whose flow depends on both levels), with a second feed into the lower tank so that both
levels can be set. Flows follow Torricelli's law:

    A1 dh1/dt = q1 - q12,               q12 = c12 sqrt(h1 - h2)
    A2 dh2/dt = q2 + q12 - q_out,       q_out = c2 sqrt(h2)

Linearized at the nominal point, each valve is a resistance ``R = dh / dq = 2 Δh / q`` (R12 between
the tanks, R2 at the outlet), and the steady-state gains are the textbook's

    h1 = (R12 + R2) q1 + R2 q2,     h2 = R2 q1 + R2 q2

so the relative gain of the diagonal pairing is ``λ11 = 1 + R2 / R12``: the feed into the upper
tank raises both levels, and a loop on h2 fights the loop on h1 whenever either moves. At the
nominal point (q1 = q2 = 0.01 m³/s, h1 = 1.4 m, h2 = 1.0 m: R12 = 80, R2 = 100 s/m²) λ11 = 2.25,
outside (0.5, 2), while G(0) is well conditioned (condition number 7.7 in the normalized
coordinates), so the rule of :mod:`autoctl.analysis.decoupling` chooses a static decoupler.
Cross sections A1 = A2 = 0.1 m² give time constants of about 10 s.

A counter-example to static decoupling (``bench/bench_decoupler.py``, docs/benchmarks.md): the
decoupler cancels q1's effect on h2 with q2, which acts directly on tank 2, while q1 reaches tank 2
only through tank 1. Above about 1 / (open-loop time constant) the cancellation arrives before what
it cancels, and the decoupled plant interacts more than the plant itself; tuned loops are that fast,
and the tuned decentralized PI ends with the better J. (The blending tank, whose rows share one lag,
is decoupled at every frequency.)

Expected pairing: h1 <-> q1 and h2 <-> q2 (λ11 = 2.25; the other pairing has λ12 = -1.25 < 0).
"""

from autoctl.plant.symbolic_math import fmax, sqrt

A1, A2 = 0.1, 0.1                  # m^2
Q1_NOM, Q2_NOM = 0.01, 0.01        # m^3/s
H1_NOM, H2_NOM = 1.4, 1.0          # m
C12 = Q1_NOM / (H1_NOM - H2_NOM) ** 0.5     # m^2.5/s, so that q12 = q1 at nominal
C2 = (Q1_NOM + Q2_NOM) / H2_NOM ** 0.5      # m^2.5/s, so that q_out = q1 + q2 at nominal


def interacting_tanks_rhs(t, h, q, d):
    """dh/dt (m/s) for levels h (m) and feeds q (m^3/s)."""
    q12 = C12 * sqrt(fmax(h[0] - h[1], 0.0))
    q_out = C2 * sqrt(fmax(h[1], 0.0))
    return [(q[0] - q12) / A1, (q[1] + q12 - q_out) / A2]


def interacting_tanks_outputs(t, h, q, d):
    """Levels [h1, h2] (m)."""
    return [h[0], h[1]]


MODEL_METADATA = {
    "name": "interacting_tanks",
    "description": "Two interacting tanks with a feed into each (textbook interacting two-tank system); 2x2 level "
                   "control with strong interaction.",
    "functions": {"rhs": "interacting_tanks_rhs", "outputs": "interacting_tanks_outputs"},
    "time_unit": "s",
    "states": [
        {"name": "h1", "unit": "m", "nominal": H1_NOM, "lower": 0.0, "upper": 3.0, "description": "level in tank 1"},
        {"name": "h2", "unit": "m", "nominal": H2_NOM, "lower": 0.0, "upper": 3.0, "description": "level in tank 2"},
    ],
    "mvs": [
        {"name": "q1", "unit": "m^3/s", "nominal": Q1_NOM, "bounds": [0.0, 0.02], "description": "feed into tank 1"},
        {"name": "q2", "unit": "m^3/s", "nominal": Q2_NOM, "bounds": [0.0, 0.02], "description": "feed into tank 2"},
    ],
    "cvs": [
        {"name": "L1", "unit": "m", "nominal": H1_NOM, "normalization": {"kind": "nominal_centered", "span": 0.5},
         "description": "level of tank 1"},
        {"name": "L2", "unit": "m", "nominal": H2_NOM, "normalization": {"kind": "nominal_centered", "span": 0.5},
         "description": "level of tank 2"},
    ],
    "disturbances": [],
    "constants": {"A1": A1, "A2": A2},
}
