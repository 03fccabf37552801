"""A seeded generator of SISO design-to-goals tasks, and their independent check with python-control.

Each task is a transfer function of one class (below), written as a real source-model file (a
state-space realization, Padé for dead time), with goals a PI can meet *by construction*: a
python-control search over physical PI gains finds reference controllers of the plant, one is drawn
whose settling time falls in the class's window, and the goals are loosened from its figures:

* ``settling_time_max`` = reference settling x U(1.25, 1.6) (and, for the slow window,
  ``settling_time_min`` = reference x U(0.5, 0.7)): a window the reference meets;
* ``phase_margin_min_deg`` = U(35, min(55, reference PM - 5));
* ``steady_state_error_max_percent`` = U(0.5, 2).

Classes (time unit s; gains and time constants drawn per task):

========================  =========================================  ==========================
class                     G(s)                                        settling window (x 4 tau)
========================  =========================================  ==========================
first_order_fast          K / (tau s + 1)                             0.15 - 0.35
first_order_moderate      K / (tau s + 1)                             0.5 - 1.0
first_order_slow          K / (tau s + 1)                             1.5 - 3.0 (plus a minimum)
first_order_unstable      K / (tau s - 1)                             any
fopdt_pade                K e^{-theta s} / (tau s + 1), Padé (2, 2)   any
second_order_stable       K / ((tau1 s + 1)(tau2 s + 1))              any
second_order_unstable     K / ((tau1 s - 1)(tau2 s + 1)), tau2 << tau1 any
higher_order              K / (tau s + 1)^n, n = 3..4                 any
========================  =========================================  ==========================

:func:`verify` is the independent check: the tuned normalized gains are turned into the physical
PI ``C(s) = Kp + Ki / s`` and judged with python-control alone (``feedback``, ``step_info``,
``stability_margins``, ``dcgain``) on the original transfer function, not with autoctl's numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import control
import numpy as np

CLASSES = ("first_order_fast", "first_order_moderate", "first_order_slow", "first_order_unstable", "fopdt_pade",
           "second_order_stable", "second_order_unstable", "higher_order")
WINDOWS = {"first_order_fast": (0.15, 0.35), "first_order_moderate": (0.5, 1.0), "first_order_slow": (1.5, 3.0)}
CV_SPAN = 1.0          # nominal-centered span of the CV (physical = normalized, step 0.1)
MV_RANGE_FACTOR = 50.0  # MV bounds +- this x (CV span / |K|): wide enough never to saturate a 0.1 step


@dataclass
class Task:
    name: str
    klass: str
    plant: control.TransferFunction       # the physical plant (Padé included)
    gain: float
    tau: float                            # dominant time constant (s)
    goals: dict
    reference: dict = field(default_factory=dict)  # the PI the goals were loosened from


def _plant(klass: str, rng: np.random.Generator):
    s = control.tf("s")
    K = float(rng.choice([-1, 1]) * 10 ** rng.uniform(-0.5, 0.7))
    tau = float(10 ** rng.uniform(-0.5, 1.5))
    if klass.startswith("first_order") and klass != "first_order_unstable":
        return K / (tau * s + 1), K, tau
    if klass == "first_order_unstable":
        return K / (tau * s - 1), K, tau
    if klass == "fopdt_pade":
        theta = float(tau * rng.uniform(0.05, 0.3))
        num, den = control.pade(theta, 2)
        return K / (tau * s + 1) * control.tf(num, den), K, tau
    if klass == "second_order_stable":
        tau2 = float(tau * rng.uniform(0.1, 0.8))
        return K / ((tau * s + 1) * (tau2 * s + 1)), K, tau
    if klass == "second_order_unstable":
        tau2 = float(tau * rng.uniform(0.02, 0.1))
        return K / ((tau * s - 1) * (tau2 * s + 1)), K, tau
    n = int(rng.integers(3, 5))
    return K / (tau * s + 1) ** n, K, tau * n


def closed_loop_figures(G, kp: float, ki: float, horizon: float, band: float = 0.02) -> dict | None:
    """python-control figures of the unity-feedback loop with ``C = kp + ki / s`` (None: unstable).

    ``horizon`` (s) is the step-response window; a response that has not settled inside it gets
    an infinite settling time.
    """
    s = control.tf("s")
    L = (kp + ki / s) * G
    T = control.feedback(L, 1)
    poles = control.poles(T)
    if np.max(poles.real) >= -1e-9:
        return None
    try:
        info = control.step_info(T, timepts=np.linspace(0.0, horizon, 6000), SettlingTimeThreshold=band)
    except IndexError:  # the response never reached 90 % of its final value inside the window
        info = {"SettlingTime": math.inf, "RiseTime": math.inf, "Overshoot": math.nan}
    if info["SettlingTime"] >= 0.95 * horizon:
        info = {**info, "SettlingTime": math.inf}
    gm, pm = control.stability_margins(L)[:2]
    return {"settling_time": float(info["SettlingTime"]), "rise_time": float(info["RiseTime"]),
            "overshoot_percent": float(info["Overshoot"]), "phase_margin_deg": float(pm),
            "gain_margin": float(gm), "steady_state_error_percent": abs(1.0 - float(control.dcgain(T))) * 100.0,
            "pole_real_max": float(np.max(poles.real))}


def _references(G, K: float, tau: float, rng: np.random.Generator, n: int = 120) -> list[dict]:
    """Random stable PIs of ``G`` with PM >= 45 deg and overshoot <= 25 % (python-control)."""
    out = []
    sign = math.copysign(1.0, K)
    for _ in range(n):
        kp = sign * 10 ** rng.uniform(-1.3, 1.5) / abs(K)
        ti = tau * 10 ** rng.uniform(-1.3, 0.8)
        fig = closed_loop_figures(G, kp, kp / ti, horizon=40 * tau)
        if fig and fig["phase_margin_deg"] >= 45 and fig["overshoot_percent"] <= 25 and math.isfinite(
                fig["settling_time"]):
            out.append({"kp": kp, "ki": kp / ti, **fig})
    return out


def generate(klass: str, seed: int) -> Task:
    """One task of ``klass`` from ``seed`` (redraws the plant until a reference PI exists)."""
    rng = np.random.default_rng([CLASSES.index(klass), seed])
    for _ in range(50):
        G, K, tau = _plant(klass, rng)
        refs = _references(G, K, tau, rng)
        window = WINDOWS.get(klass)
        if window:
            refs = [r for r in refs if window[0] * 4 * tau <= r["settling_time"] <= window[1] * 4 * tau]
        if refs:
            break
    else:  # pragma: no cover - the draws above always find one in practice
        raise RuntimeError(f"no PI reference for {klass} seed {seed}")
    ref = refs[int(rng.integers(len(refs)))]
    goals = {"settling_time_max": round(ref["settling_time"] * rng.uniform(1.25, 1.6), 4),
             "phase_margin_min_deg": round(float(rng.uniform(35, min(55, ref["phase_margin_deg"] - 5))), 1),
             "steady_state_error_max_percent": round(float(rng.uniform(0.5, 2.0)), 2)}
    if klass == "first_order_slow":
        goals["settling_time_min"] = round(ref["settling_time"] * rng.uniform(0.5, 0.7), 4)
    return Task(f"{klass}_{seed}", klass, G, K, tau, {"cvs": {"y": goals}}, ref)


# ------------------------------------------------------------------ the task as a source model
def write_model(task: Task, directory: Path) -> Path:
    """A source-model file of the task's plant: ``dx = A x + B u``, ``y = C x`` (nominal 0)."""
    ss = control.tf2ss(task.plant)
    A, B, C, D = (np.asarray(m, float) for m in (ss.A, ss.B, ss.C, ss.D))
    if np.any(np.abs(D) > 0):
        raise ValueError("the suite's plants are strictly proper")
    n = A.shape[0]
    u_max = MV_RANGE_FACTOR * CV_SPAN / abs(task.gain)
    meta = {
        "name": task.name, "description": f"{task.klass}: {task.plant}".replace("\n", " "),
        "functions": {"rhs": "rhs", "outputs": "outputs"}, "time_unit": "s",
        "states": [{"name": f"x{i}", "nominal": 0.0} for i in range(n)],
        "mvs": [{"name": "u", "nominal": 0.0, "bounds": [-u_max, u_max]}],
        "cvs": [{"name": "y", "nominal": 0.0, "normalization": {"kind": "nominal_centered", "span": CV_SPAN}}],
        "disturbances": [],
        "goals": task.goals,
    }
    text = (f"A = {A.tolist()!r}\nB = {B[:, 0].tolist()!r}\nC = {C[0].tolist()!r}\nN = {n}\n\n"
            "def rhs(t, x, u, d):\n    return [sum(A[i][j] * x[j] for j in range(N)) + B[i] * u[0] for i in range(N)]\n\n"
            "def outputs(t, x, u, d):\n    return [sum(C[j] * x[j] for j in range(N))]\n\n"
            f"MODEL_METADATA = {meta!r}\n")
    path = Path(directory) / f"{task.name}.py"
    path.write_text(text)
    return path


def physical_pi(plant, spec, theta) -> tuple[float, float]:
    """The normalized PI of ``spec`` at ``theta`` as physical ``(Kp, Ki)`` (MV unit per CV unit [per s])."""
    mv, cv = plant.mvs[0], plant.cvs[0]
    sign = spec.loops[0].sign
    kp_n, ki_n = theta[spec.parameter_index(0, "kp")], theta[spec.parameter_index(0, "ki")]
    scale = cv.normalization.gain / mv.normalization.gain  # u_n = g_u u + o_u, e_n = g_y e
    return sign * kp_n * scale, sign * ki_n * scale


def verify(task: Task, kp: float, ki: float) -> dict:
    """python-control's verdict on the physical PI: every goal met or not, with the figures."""
    goals = task.goals["cvs"]["y"]
    fig = closed_loop_figures(task.plant, kp, ki, horizon=max(40 * task.tau, 20 * goals["settling_time_max"]))
    if fig is None:
        return {"met": False, "reason": "closed loop unstable"}
    checks = {
        "settling_time_max": fig["settling_time"] <= goals["settling_time_max"],
        "phase_margin_min_deg": fig["phase_margin_deg"] >= goals["phase_margin_min_deg"],
        "steady_state_error_max_percent": fig["steady_state_error_percent"] <= goals["steady_state_error_max_percent"],
    }
    if "settling_time_min" in goals:
        checks["settling_time_min"] = fig["settling_time"] >= goals["settling_time_min"]
    missed = [k for k, ok in checks.items() if not ok]
    return {"met": not missed, "missed": missed, **fig}
