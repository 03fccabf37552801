"""A seeded generator of SISO design-to-goals tasks, and their independent check with python-control.

Each task is a transfer function of one class (below), written as a real source-model file (a
state-space realization, Padé for dead time), with goals a reference controller meets *by
construction*: a python-control search over physical PI gains (PID gains for the last two
classes) finds reference controllers of the plant (stable, PM >= 45 deg, overshoot <= 25 %, settled
inside the window), one is drawn whose settling time falls in the class's window, and the goals are
loosened from its figures:

* ``settling_time_max`` = reference settling x U(1.25, 1.6) (and, for the slow window,
  ``settling_time_min`` = reference x U(0.5, 0.7)): a window the reference meets;
* ``phase_margin_min_deg`` = U(35, min(55, reference PM - 5));
* ``steady_state_error_max_percent`` = U(0.5, 2);
* ``lightly_damped`` only: ``overshoot_max_percent`` = reference overshoot + U(5, 10).

The PID is ``C(s) = Kp + Ki / s + Kd s / (Tf s + 1)`` with ``Tf = Td / N``, ``Td = Kd / Kp``,
derivative on the measurement (autoctl's PID: set-point weights b = 1, c = 0).

Classes (time unit s; gains and time constants drawn per task):

==========================  ================================================  ===========================
class                       G(s)                                              settling window (x 4 tau)
==========================  ================================================  ===========================
first_order_fast            K / (tau s + 1)                                   0.15 - 0.35
first_order_moderate        K / (tau s + 1)                                   0.5 - 1.0
first_order_slow            K / (tau s + 1)                                   1.5 - 3.0 (plus a minimum)
first_order_unstable        K / (tau s - 1)                                   any
fopdt_pade                  K e^{-theta s} / (tau s + 1), Padé (2, 2)         any
second_order_stable         K / ((tau1 s + 1)(tau2 s + 1))                    any
second_order_unstable       K / ((tau1 s - 1)(tau2 s + 1)), tau2 << tau1      any
higher_order                K / (tau s + 1)^n, n = 3..4                       any
second_order_unstable_pair  K / ((tau1 s - 1)(tau2 s - 1)), tau1/tau2 1.5-5   any (PID reference)
lightly_damped              K w^2 / (s^2 + 2 zeta w s + w^2), zeta 0.05-0.2   any (PID reference)
pade_canonical              K e^{-theta s} / (tau s + 1), Padé (5, 5),        any
                            theta/tau 0.02-0.3, controllable canonical form
unstable_with_lags          K / ((tau s - 1)(tau2 s + 1)(tau3 s + 1)),        any (PID reference)
                            tau2, tau3 = tau x U(0.03, 0.15)
third_order_unstable_pair   K / ((tau s - 1)(tau2 s - 1)(tau3 s + 1)),        any (PID reference, PM >= 35)
                            tau/tau2 1.5-5, tau3 = tau2 x U(0.01, 0.06)
==========================  ================================================  ===========================

The last three (issue 20): ``pade_canonical`` is written as the controller canonical form of the
transfer function itself (scipy ``tf2ss``; max |A| from ~1 to ~1e16), which tests that autoctl's
numerics do not depend on the basis. ``third_order_unstable_pair`` is drawn where a PID can work:
a PID stabilizes ``1 / ((s - a)(s - b)(s + c))`` only if ``c > a + b`` (the closed-loop poles keep
the plant's pole sum; ``autoctl.controller.structure.third_order_pid_condition``), and gets
usable margins only when the lag is much faster still; its reference search keeps PIDs with
PM >= 35 deg (the drawn lag, 17-100 x the faster unstable pole, leaves at most ~50 deg) and its
goals ask a PM of 30 deg and up. A plant for which no reference PID is found is redrawn, as in
every class.

``second_order_unstable_pair`` has two right-half-plane poles: a PI cannot stabilize it with the
margins asked, so it tests that autoctl picks PID where the dynamics need it. ``lightly_damped`` is
stable and a slow PI does stabilize it, but its goals come from a PID reference and are kept only
where no PI of a random search meets them even with a settling time 1.5 x the maximum (otherwise
the reference, then the plant, is redrawn): it tests that autoctl picks PID where a goal cannot be
met with PI. The new classes come last in :data:`CLASSES`, so the random streams (seeded by the
class index) of the first eight are those they always had.

:func:`verify` is the independent check: the tuned normalized gains are turned into the physical
PI or PID (:func:`physical_controller`) and judged with python-control alone (``step_info``,
``stability_margins``, ``dcgain``) on the original transfer function, not with autoctl's numbers:
the set-point response ``Y/R = G (Kp + Ki/s) / (1 + G C)`` (the derivative acts on the
measurement only), the margins of ``L = G C``. ``verify(..., dt=...)`` judges the digital loop
autoctl actually runs instead (the plant under zero-order hold, the engine's difference
equations): its figures are the ones autoctl's own verdicts measure, so the two checks together
tell a tuning miss from a continuous-versus-sampled difference.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import control
import numpy as np

CLASSES = ("first_order_fast", "first_order_moderate", "first_order_slow", "first_order_unstable", "fopdt_pade",
           "second_order_stable", "second_order_unstable", "higher_order",
           # PID classes: appended, so the classes above keep their random streams (seeded by index)
           "second_order_unstable_pair", "lightly_damped",
           # issue 20's classes: appended for the same reason
           "pade_canonical", "unstable_with_lags", "third_order_unstable_pair")
PID_CLASSES = ("second_order_unstable_pair", "lightly_damped", "unstable_with_lags", "third_order_unstable_pair")
#: Padé order of ``pade_canonical``: high enough that its controllable canonical realization is
#: badly scaled (max |A| grows like (order / theta)^order; up to ~1e16 for the drawn dead times).
CANONICAL_PADE_ORDER = 5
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
    if klass == "second_order_unstable_pair":
        tau2 = float(tau / rng.uniform(1.5, 5.0))
        return K / ((tau * s - 1) * (tau2 * s - 1)), K, tau
    if klass == "lightly_damped":
        zeta, w = float(rng.uniform(0.05, 0.2)), 1.0 / tau
        return K * w ** 2 / (s ** 2 + 2 * zeta * w * s + w ** 2), K, tau
    if klass == "pade_canonical":
        theta = float(tau * rng.uniform(0.02, 0.3))
        num, den = control.pade(theta, CANONICAL_PADE_ORDER)
        return K / (tau * s + 1) * control.tf(num, den), K, tau
    if klass == "unstable_with_lags":
        tau2, tau3 = (float(tau * rng.uniform(0.03, 0.15)) for _ in range(2))
        return K / ((tau * s - 1) * (tau2 * s + 1) * (tau3 * s + 1)), K, tau
    if klass == "third_order_unstable_pair":
        # The lag must be faster than both unstable poles together (1/tau3 > 1/tau + 1/tau2): with
        # less, no PID stabilizes the plant (third_order_pid_condition); drawn inside it.
        tau2 = float(tau / rng.uniform(1.5, 5.0))
        tau3 = float(tau2 * rng.uniform(0.01, 0.06))
        return K / ((tau * s - 1) * (tau2 * s - 1) * (tau3 * s + 1)), K, tau
    n = int(rng.integers(3, 5))
    return K / (tau * s + 1) ** n, K, tau * n


def closed_loop_figures(G, kp: float, ki: float, horizon: float, band: float = 0.02, kd: float = 0.0,
                        tf: float | None = None, b: float = 1.0, c: float = 0.0) -> dict | None:
    """python-control figures of the unity-feedback loop with ``C = kp + ki / s [+ kd s / (tf s + 1)]``.

    None when the closed loop is unstable. ``horizon`` (s) is the step-response window; a response
    that has not settled inside it gets an infinite settling time. A PID has the ISA set-point
    weights ``b`` (proportional) and ``c`` (derivative; 0, the default: on the measurement only), so
    the set-point response is ``G (b kp + ki / s + c kd s / (tf s + 1)) / (1 + G C)``.
    """
    if kd:
        if not tf or tf <= 0:
            raise ValueError("a PID (kd != 0) needs its derivative filter time constant tf > 0")
        T, L = _pid_loop(G, kp, ki, kd, tf, b, c)
    else:
        s = control.tf("s")
        L = (kp + ki / s) * G
        T = control.feedback(L, 1)
    poles = control.poles(T)
    if np.max(poles.real) >= -1e-9:
        return None
    return {**_step_and_margins(T, L, np.linspace(0.0, horizon, 6000), band), "pole_real_max": float(np.max(poles.real))}


def _step_and_margins(T, L, timepts: np.ndarray, band: float) -> dict:
    """``step_info`` of the stable closed loop ``T`` on ``timepts``, margins of ``L``, steady-state error.

    A response not settled before 95 % of the window gets an infinite settling time.
    """
    try:
        info = control.step_info(T, timepts=timepts, SettlingTimeThreshold=band)
    except IndexError:  # the response never reached 90 % of its final value inside the window
        info = {"SettlingTime": math.inf, "RiseTime": math.inf, "Overshoot": math.nan}
    if not info["SettlingTime"] < 0.95 * timepts[-1]:  # NaN too: step_info's word for "never settled"
        info = {**info, "SettlingTime": math.inf}
    with warnings.catch_warnings():  # python-control's note that it falls back to the frequency response
        warnings.filterwarnings("ignore", message="stability_margins: Falling back", category=UserWarning)
        gm, pm = control.stability_margins(L)[:2]
    return {"settling_time": float(info["SettlingTime"]), "rise_time": float(info["RiseTime"]),
            "overshoot_percent": float(info["Overshoot"]), "phase_margin_deg": float(pm),
            "gain_margin": float(gm), "steady_state_error_percent": abs(1.0 - float(control.dcgain(T))) * 100.0}


def _pid_loop(G, kp: float, ki: float, kd: float, tf: float, b: float = 1.0, c: float = 0.0):
    """``(T, L)`` of the ISA PID with set-point weights ``b``, ``c``, as polynomials (no cancelled poles).

    ``C = (kp s (tf s + 1) + ki (tf s + 1) + kd s^2) / (s (tf s + 1))``; the set-point path ``Cr`` is
    the same with ``b kp`` and ``c kd``, so ``T = Ng Nr / (Dg s (tf s + 1) + Ng Nc)``: built from the
    characteristic polynomial directly, because ``feedback`` times ``Cr`` would keep a pole and a
    zero at the origin that cancel.
    """
    ng, dg = np.asarray(G.num[0][0], float), np.asarray(G.den[0][0], float)

    def numerator(p, d):  # p s (tf s + 1) + ki (tf s + 1) + d s^2
        return np.polyadd(np.polyadd(p * np.array([tf, 1.0, 0.0]), ki * np.array([tf, 1.0])), d * np.array([1.0, 0.0, 0.0]))

    nc, dc = numerator(kp, kd), np.array([tf, 1.0, 0.0])
    characteristic = np.polyadd(np.polymul(dg, dc), np.polymul(ng, nc))
    T = control.tf(np.polymul(ng, numerator(b * kp, c * kd)), characteristic)
    L = control.tf(np.polymul(ng, nc), np.polymul(dg, dc))
    return T, L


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


def _pid_references(G, K: float, tau: float, rng: np.random.Generator, n: int = 200,
                    kp_decades: tuple[float, float] = (-1.5, 1.5), pm_min: float = 45.0) -> list[dict]:
    """Random stable PIDs of ``G`` (``Tf = Td / N``, N in 5..40) with PM >= ``pm_min`` deg and overshoot <= 25 %."""
    out = []
    sign = math.copysign(1.0, K)
    for _ in range(n):
        kp = sign * 10 ** rng.uniform(*kp_decades) / abs(K)
        ti, td = tau * 10 ** rng.uniform(-1.3, 1.5), tau * 10 ** rng.uniform(-1.5, 0.5)
        tf = td / 10 ** rng.uniform(0.7, 1.6)
        fig = closed_loop_figures(G, kp, kp / ti, horizon=40 * tau, kd=kp * td, tf=tf)
        if fig and fig["phase_margin_deg"] >= pm_min and fig["overshoot_percent"] <= 25 and math.isfinite(
                fig["settling_time"]):
            out.append({"kp": kp, "ki": kp / ti, "kd": kp * td, "tf": tf, **fig})
    return out


#: PID reference gains' range (decades of ``Kp |K|``): two unstable poles need ``Kp |K| > 1``.
#: Reference phase margin (deg) where the default 45 is out of reach: two unstable poles and a lag
#: leave a PID at most ~45 deg even with the lag 30x faster than the faster unstable pole; the
#: goals' minimum is drawn below the reference's, from REFERENCE_PM_MIN - 5 up.
REFERENCE_PM_MIN = {"third_order_unstable_pair": 35.0}
PID_KP_DECADES = {"second_order_unstable_pair": (0.0, 2.0), "lightly_damped": (-1.5, 1.5),
                  "unstable_with_lags": (0.0, 2.0), "third_order_unstable_pair": (0.0, 2.5)}
#: lightly_damped: a PI of the search "meets" the goals when it settles within this x the maximum
#: (a margin for what the random search may have missed).
PI_SEARCH_SETTLING_SLACK = 1.5


#: The PI search's step-response window (x tau): a PI settles a lightly damped plant slowly (the
#: open loop's own 2 % settling is 4 / (zeta w), up to 80 tau), and must not be missed for that.
PI_SEARCH_HORIZON_TAU = 400.0


def _pi_candidates(G, K: float, tau: float, rng: np.random.Generator, n: int = 150) -> list[dict]:
    """Stable, settled PIs of a random search wider than :func:`_references`' (the "PI cannot" check)."""
    sign = math.copysign(1.0, K)
    out = []
    for _ in range(n):
        kp = sign * 10 ** rng.uniform(-2.0, 1.5) / abs(K)
        ti = tau * 10 ** rng.uniform(-1.5, 1.5)
        fig = closed_loop_figures(G, kp, kp / ti, horizon=PI_SEARCH_HORIZON_TAU * tau)
        if fig and math.isfinite(fig["settling_time"]):
            out.append(fig)
    return out


def _pi_meets(candidates: list[dict], goals: dict) -> bool:
    return any(f["phase_margin_deg"] >= goals["phase_margin_min_deg"]
               and f["settling_time"] <= PI_SEARCH_SETTLING_SLACK * goals["settling_time_max"]
               and f["overshoot_percent"] <= goals.get("overshoot_max_percent", math.inf)
               and f["steady_state_error_percent"] <= goals["steady_state_error_max_percent"]
               for f in candidates)


def _pi_best_settling(candidates: list[dict], goals: dict) -> float:
    """The searched PIs' shortest settling time among those meeting every goal but settling (inf: none)."""
    return min((f["settling_time"] for f in candidates
                if f["phase_margin_deg"] >= goals["phase_margin_min_deg"]
                and f["overshoot_percent"] <= goals.get("overshoot_max_percent", math.inf)), default=math.inf)


def _loosened_goals(klass: str, ref: dict, rng: np.random.Generator) -> dict:
    goals = {"settling_time_max": round(ref["settling_time"] * rng.uniform(1.25, 1.6), 4),
             "phase_margin_min_deg": round(float(rng.uniform(min(35, REFERENCE_PM_MIN.get(klass, 45) - 5),
                                                             min(55, ref["phase_margin_deg"] - 5))), 1),
             "steady_state_error_max_percent": round(float(rng.uniform(0.5, 2.0)), 2)}
    if klass == "first_order_slow":
        goals["settling_time_min"] = round(ref["settling_time"] * rng.uniform(0.5, 0.7), 4)
    if klass == "lightly_damped":
        goals["overshoot_max_percent"] = round(max(0.0, ref["overshoot_percent"]) + float(rng.uniform(5, 10)), 1)
    return goals


def generate(klass: str, seed: int) -> Task:
    """One task of ``klass`` from ``seed`` (redraws the plant until a reference controller exists)."""
    if klass not in CLASSES:
        raise ValueError(f"unknown class {klass!r}; the classes are {', '.join(CLASSES)}")
    rng = np.random.default_rng([CLASSES.index(klass), seed])
    if klass in PID_CLASSES:
        return _generate_pid(klass, seed, rng)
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
    goals = _loosened_goals(klass, ref, rng)
    return Task(f"{klass}_{seed}", klass, G, K, tau, {"cvs": {"y": goals}}, ref)


def _generate_pid(klass: str, seed: int, rng: np.random.Generator) -> Task:
    """A PID-class task: goals from a PID reference (lightly_damped: only goals no searched PI meets)."""
    for _ in range(20):
        G, K, tau = _plant(klass, rng)
        refs = _pid_references(G, K, tau, rng, kp_decades=PID_KP_DECADES[klass],
                               pm_min=REFERENCE_PM_MIN.get(klass, 45.0))
        pis = _pi_candidates(G, K, tau, rng) if klass == "lightly_damped" else []
        order = rng.permutation(len(refs))
        for i in order[:10]:  # a few references of this plant, then a new plant
            goals = _loosened_goals(klass, refs[i], rng)
            if not _pi_meets(pis, goals):
                ref = {**refs[i], "pi_candidates": len(pis), "pi_best_settling_time": _pi_best_settling(pis, goals)}
                return Task(f"{klass}_{seed}", klass, G, K, tau, {"cvs": {"y": goals}}, ref)
    raise RuntimeError(f"no PID reference for {klass} seed {seed}")  # pragma: no cover


# ------------------------------------------------------------------ the task as a source model
def _plant_text(task: Task) -> str:
    """The task's plant as one line of text, without python-control's automatic system name
    (``sys[N]``, a process-wide counter), so a model file's text, and the design's plant hash, do not
    depend on how many systems were built before it."""
    return re.sub(r"sys\[\d+\]", "", f"{task.klass}: {task.plant}").replace("\n", " ")


def write_model(task: Task, directory: Path) -> Path:
    """A source-model file of the task's plant: ``dx = A x + B u``, ``y = C x`` (nominal 0)."""
    if task.klass == "pade_canonical":  # the controller canonical form itself, whatever python-control picks
        from scipy.signal import tf2ss

        A, B, C, D = tf2ss(np.asarray(task.plant.num[0][0], float), np.asarray(task.plant.den[0][0], float))
    else:
        ss = control.tf2ss(task.plant)
        A, B, C, D = (np.asarray(m, float) for m in (ss.A, ss.B, ss.C, ss.D))
    if np.any(np.abs(D) > 0):
        raise ValueError("the suite's plants are strictly proper")
    n = A.shape[0]
    u_max = MV_RANGE_FACTOR * CV_SPAN / abs(task.gain)
    meta = {
        "name": task.name, "description": _plant_text(task),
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


class PhysicalController(NamedTuple):
    """Loop 0's controller in physical units: Kp (MV unit per CV unit), Ki (per s), Kd (times s),
    the derivative filter Tf (s; None for PI) and the ISA set-point weights b, c."""

    kp: float
    ki: float
    kd: float
    tf: float | None
    b: float = 1.0
    c: float = 0.0


def physical_controller(plant, spec, theta) -> PhysicalController:
    """Loop 0 of ``spec`` at ``theta`` as physical ``(kp, ki, kd, tf, b, c)``.

    Kp, Ki and Kd share the normalization scale (``u_n = g_u u + o_u``, ``e_n = g_y e``, so a
    normalized gain is ``g_y / g_u`` times the physical one) and the loop sign; ``tf`` is the loop's
    derivative filter, already in the model time unit. A PI loop has ``kd = 0``, ``tf = None``.
    """
    mv, cv = plant.mvs[0], plant.cvs[0]
    loop = spec.loops[0]
    scale = loop.sign * cv.normalization.gain / mv.normalization.gain
    kp, ki = (float(theta[spec.parameter_index(0, kind)] * scale) for kind in ("kp", "ki"))
    if 0 not in spec.pid_loops:
        return PhysicalController(kp, ki, 0.0, None)
    return PhysicalController(kp, ki, float(theta[spec.parameter_index(0, "kd")] * scale),
                              float(loop.derivative_filter_s), float(loop.setpoint_weight_b),
                              float(loop.setpoint_weight_c))


def physical_pi(plant, spec, theta) -> tuple[float, float]:
    """The normalized PI of ``spec`` at ``theta`` as physical ``(Kp, Ki)`` (MV unit per CV unit [per s])."""
    return physical_controller(plant, spec, theta)[:2]


def sampled_loop_figures(G, kp: float, ki: float, dt: float, horizon: float, band: float = 0.02, kd: float = 0.0,
                         tf: float | None = None, b: float = 1.0, c: float = 0.0) -> dict | None:
    """The figures of the *digital* loop autoctl runs: ``G`` under zero-order hold, sampled every ``dt``.

    The controller is the engine's difference equation (``autoctl.controller.pi``): ``u_k = kp e_k +
    ki I_k`` with ``I_{k+1} = I_k + dt e_k``, i.e. ``ki dt / (z - 1)``; the derivative on the
    measurement is the step-invariant ``(kd / tf)(z - 1) / (z - a)``, ``a = exp(-dt / tf)``; the
    set-point path weighs kp by ``b`` and the derivative by ``c``. Same keys as
    :func:`closed_loop_figures` (None: unstable); settling on the samples.
    """
    Gd = control.tf(control.c2d(control.ss(G), dt, "zoh"))
    ng, dg = np.asarray(Gd.num[0][0], float), np.asarray(Gd.den[0][0], float)
    if kd:
        filt = np.array([1.0, -math.exp(-dt / tf)])

        def numerator(p, d):  # over (z - 1)(z - a): p (z - 1)(z - a) + ki dt (z - a) + (d / tf)(z - 1)^2
            return np.polyadd(np.polymul(np.array([p, ki * dt - p]), filt), (d / tf) * np.array([1.0, -2.0, 1.0]))

        nc, dc = numerator(kp, kd), np.polymul([1.0, -1.0], filt)
        nt = np.polymul(ng, numerator(b * kp, c * kd))
    else:
        nc, dc = np.array([kp, ki * dt - kp]), np.array([1.0, -1.0])  # kp (z - 1) + ki dt over (z - 1)
        nt = np.polymul(ng, nc)
    characteristic = np.polyadd(np.polymul(dg, dc), np.polymul(ng, nc))
    poles = np.roots(characteristic)
    if np.max(np.abs(poles)) >= 1.0 - 1e-12:
        return None
    T = control.tf(nt, characteristic, dt)
    L = control.tf(np.polymul(ng, nc), np.polymul(dg, dc), dt)
    n = int(min(horizon / dt, 200_000))
    return {**_step_and_margins(T, L, np.arange(n) * dt, band), "pole_abs_max": float(np.max(np.abs(poles)))}


def verify(task: Task, kp: float, ki: float, kd: float = 0.0, tf: float | None = None, *, b: float = 1.0,
           c: float = 0.0, dt: float | None = None) -> dict:
    """python-control's verdict on the physical PI or PID: every goal met or not, with the figures.

    The continuous controller by default; with ``dt`` the digital loop autoctl runs
    (:func:`sampled_loop_figures`), which is what its own frequency-domain verdicts measure.
    """
    goals = task.goals["cvs"]["y"]
    horizon = max(40 * task.tau, 20 * goals["settling_time_max"])
    if dt is None:
        fig = closed_loop_figures(task.plant, kp, ki, horizon=horizon, kd=kd, tf=tf, b=b, c=c)
    else:
        fig = sampled_loop_figures(task.plant, kp, ki, dt, horizon=horizon, kd=kd, tf=tf, b=b, c=c)
    if fig is None:
        return {"met": False, "missed": ["closed loop unstable"], "reason": "closed loop unstable"}
    checks = {
        "settling_time_max": fig["settling_time"] <= goals["settling_time_max"],
        "phase_margin_min_deg": fig["phase_margin_deg"] >= goals["phase_margin_min_deg"],
        "steady_state_error_max_percent": fig["steady_state_error_percent"] <= goals["steady_state_error_max_percent"],
    }
    if "settling_time_min" in goals:
        checks["settling_time_min"] = fig["settling_time"] >= goals["settling_time_min"]
    if "overshoot_max_percent" in goals:
        checks["overshoot_max_percent"] = fig["overshoot_percent"] <= goals["overshoot_max_percent"]
    missed = [k for k, ok in checks.items() if not ok]
    return {"met": not missed, "missed": missed, **fig}
