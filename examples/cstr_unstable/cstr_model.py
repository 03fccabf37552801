"""Exothermic CSTR at its open-loop unstable middle steady state; time in minutes.

Physics: an irreversible first-order reaction A -> B in a cooled, perfectly mixed tank of constant
volume. Component and energy balances (Seborg, Edgar, Mellichamp & Doyle, *Process Dynamics and
Control*, 3rd ed., Wiley 2011, Example 2.5 / Exercise 2.6; the same parameter set is the widely used
APMonitor CSTR benchmark):

    dC_A/dt = q/V (C_Af - C_A) - k(T) C_A
    dT/dt   = q/V (T_f - T) + (-ΔH)/(ρ C_p) k(T) C_A + UA/(V ρ C_p) (T_c - T),   k(T) = k0 exp(-E/(R T))

Parameters: V = 100 L, q = 100 L/min, C_Af = 1 mol/L, T_f = 350 K, ρ = 1000 g/L, C_p = 0.239 J/(g K),
-ΔH = 5e4 J/mol, E/R = 8750 K, k0 = 7.2e10 1/min, UA = 5e4 J/(min K).

With the coolant at T_c = 300 K the plant has three steady states; this model sits on the middle
one, C_A = 0.5 mol/L, T = 350 K, whose linearization has eigenvalues -0.454 and +2.83 1/min: the
heat released by a small temperature rise outgrows the heat removed, so the reactor runs away
(to ignition) or dies out (extinction) unless a controller holds it.

MVs: coolant temperature T_c (K) and feed flow q (L/min). CVs: C_A (mol/L) and T (K). Measured
disturbance: feed temperature T_f (K).

Expected pairing: T <-> T_c and C_A <-> q. The coolant acts on the energy balance directly and is
the only input that can stabilize the runaway mode quickly; the feed flow sets the residence
time and so the conversion. The steady-state RGA of the linearization puts both relative gains on
that diagonal (positive), and the off-diagonal pairing has negative relative gains.
"""

from autoctl.plant.symbolic_math import exp

V = 100.0            # L
CAF = 1.0            # mol/L
RHO = 1000.0         # g/L
CP = 0.239           # J/(g K)
MINUS_DH = 5.0e4     # J/mol
E_OVER_R = 8750.0    # K
K0 = 7.2e10          # 1/min
UA = 5.0e4           # J/(min K)

TC_NOM = 300.0       # K
Q_NOM = 100.0        # L/min
TF_NOM = 350.0       # K
CA_NOM = 0.49991828595865606   # mol/L, the middle steady state at the nominal inputs
T_NOM = 350.0055286902127      # K


def cstr_rhs(t, x, u, d):
    """[dC_A/dt (mol/(L min)), dT/dt (K/min)]; u = [T_c, q], d = [T_f]."""
    ca, temp = x[0], x[1]
    tc, q = u[0], u[1]
    tf = d[0]
    rate = K0 * exp(-E_OVER_R / temp) * ca
    return [
        q / V * (CAF - ca) - rate,
        q / V * (tf - temp) + MINUS_DH / (RHO * CP) * rate + UA / (V * RHO * CP) * (tc - temp),
    ]


def cstr_outputs(t, x, u, d):
    """[C_A (mol/L), T (K)]."""
    return [x[0], x[1]]


MODEL_METADATA = {
    "name": "cstr_unstable",
    "description": "Exothermic CSTR at its open-loop unstable middle steady state (Seborg et al.), time in minutes.",
    "functions": {"rhs": "cstr_rhs", "outputs": "cstr_outputs"},
    "time_unit": "min",
    "states": [
        {"name": "C_A", "unit": "mol/L", "nominal": CA_NOM, "lower": 0.0, "upper": 1.0,
         "description": "concentration of A in the reactor"},
        {"name": "T", "unit": "K", "nominal": T_NOM, "lower": 250.0, "upper": 500.0, "description": "reactor temperature"},
    ],
    "mvs": [
        {"name": "T_c", "unit": "K", "nominal": TC_NOM, "bounds": [270.0, 330.0], "description": "coolant temperature"},
        {"name": "q", "unit": "L/min", "nominal": Q_NOM, "bounds": [50.0, 150.0], "description": "feed flow"},
    ],
    "cvs": [
        {"name": "C_A", "unit": "mol/L", "nominal": CA_NOM, "normalization": {"kind": "nominal_centered", "span": 0.1},
         "description": "reactor concentration of A"},
        {"name": "T", "unit": "K", "nominal": T_NOM, "normalization": {"kind": "nominal_centered", "span": 5.0},
         "description": "reactor temperature"},
    ],
    "disturbances": [
        {"name": "T_f", "unit": "K", "nominal": TF_NOM, "bounds": [340.0, 360.0],
         "source_map": {"offset": 0.0, "scale": 1.0},
         "normalization": {"kind": "nominal_centered", "span": 5.0}, "description": "feed temperature"},
    ],
    "constants": {"V": V, "CAf": CAF, "rho": RHO, "Cp": CP, "minus_dH": MINUS_DH, "E_over_R": E_OVER_R, "k0": K0,
                  "UA": UA},
    # Where else the tuned controller must hold (validation only; the tuning stays at the nominal point):
    # a feed 5 K hotter with the reactor 2 K hotter, and a leaner product (both unstable steady states too).
    "control": {"operating_points": [
        {"name": "hot feed", "setpoints": {"T": 352.0}, "disturbances": {"T_f": 355.0},
         "description": "feed 5 K hotter, reactor run 2 K hotter"},
        {"name": "lean", "setpoints": {"C_A": 0.46}, "description": "8 % less A left in the product"},
    ]},
}
