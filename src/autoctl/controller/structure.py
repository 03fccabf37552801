"""Which structure each loop gets, PI or PID, and the PID's initial gains; with the reason.

PI is the default. A loop gets PID where its own channel (its MV to its CV, on the linearization at
the nominal point) has two or more poles in the closed right half plane, poles at the origin
included: a PI controller adds one pole at the origin and one zero, which cannot move two such poles
to the left with usable margins (a second-order unstable process, a double integrator ``k/s^2`` or
an integrator with an unstable pole needs phase lead, the derivative; for ``k/s^2`` under PI the
closed-loop polynomial ``s^3 + k Kp s + k Ki`` lacks its ``s^2`` term and is never stable).
Unstable poles are counted on the channel's controllable and observable part (the PBH rank test),
poles at the origin on the channel's minimal realization (multiplicity-correct for a Jordan block),
so a mode the loop cannot see or move is not counted.

A PID loop's initial gains place the closed loop of the channel's second-order model
``(b1 s + b0) / (s^2 + a1 s + a0)`` under ideal PID at a triple pole ``-w`` (a rule for unstable
second-order processes): ``w`` is :data:`PLACEMENT_SPEED_FACTOR` times the fastest unstable rate (for
a double integrator, which has none, its integrating rate ``sqrt(|b0| / 2)``: the inverse of the
time a unit normalized MV step needs to move the CV by one normalized unit),
or faster where a settling goal asks for it, and at most :data:`MAX_W_DT` per control interval. The
derivative filter is ``Tf = Td / N`` with ``Td = Kd / Kp`` and ``N =`` :data:`DERIVATIVE_FILTER_N`.
Given a margin score of the sampled loop (the callers pass :mod:`autoctl.analysis.robustness`, which
this bottom-layer module does not import), speeds and filters are tried and the best kept.

Public API: :func:`channel_unstable_poles`, :func:`choose_structures` (a :class:`LoopStructure` per
loop), :func:`with_structures` (the spec with its PID loops converted, and the record),
:func:`as_pid_loop` and :func:`rebuilt` (one loop made PID, for the goal-driven choice of
:mod:`autoctl.goals.design_stage`) and :func:`second_order_channel`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import DesignError
from .spec import PARAMETER_KINDS, ControllerSpec, Loop, ParameterSpec

#: A pole counts as unstable when its real part exceeds this (1 / model time unit), relative to the
#: plant's fastest mode.
UNSTABLE_TOLERANCE = 1e-9
#: Unstable poles in a channel from which PID is chosen.
PID_UNSTABLE_POLES = 2
#: A channel pole counts as being at the origin when ``|p|`` is below this, relative to the plant's
#: fastest mode (a double eigenvalue 0 of a Jordan block is computed to about sqrt(machine eps)).
ORIGIN_TOLERANCE = 1e-6
#: The placed closed-loop pole, as a multiple of the fastest unstable rate.
PLACEMENT_SPEED_FACTOR = 3.0
#: The placed pole's speed times the control interval, at most (the sampled loop stays close to the
#: continuous design it came from).
MAX_W_DT = 0.1
#: Triple-pole 2 % settling time is about 8.4 / w; a settling goal Ts asks for w >= this / Ts.
SETTLING_W_FACTOR = 8.4
#: ``Tf = Td / N``: a derivative filter ten times faster than the derivative time.
DERIVATIVE_FILTER_N = 10.0
#: With a margin score: placement speeds tried (x the fastest unstable rate) and filter ratios N.
SPEED_FACTORS = (1.25, 1.5, 2.0, 3.0, 4.0, 6.0)
FILTER_NS = (5.0, 10.0, 20.0, 40.0)
#: Global admissible range of a PID loop's gains, as factors of their initial values.
PID_GLOBAL_RANGE_FACTORS = (0.01, 100.0)


@dataclass(frozen=True)
class LoopStructure:
    """The structure chosen for one loop and why."""

    cv: str
    mv: str
    structure: str  # "pi" or "pid"
    reason: str
    unstable_poles: tuple[tuple[float, float], ...] = ()  # (re, im) of the channel's unstable poles
    origin_poles: int = 0  # poles at the origin of the channel (integrators it moves and sees)

    def as_dict(self) -> dict:
        out = asdict(self)
        if not self.origin_poles:  # records of channels without integrators stay as they were
            out.pop("origin_poles")
        return out

    @property
    def critical_poles(self) -> int:
        """Unstable poles plus poles at the origin: what PI cannot handle two of."""
        return len(self.unstable_poles) + self.origin_poles


def channel_unstable_poles(A, B, C, cv_index: int, mv_index: int) -> np.ndarray:
    """Unstable eigenvalues of ``A`` both controllable from ``B[:, mv]`` and observable from ``C[cv]``."""
    A = np.atleast_2d(np.asarray(A, float))
    n = A.shape[0]
    if n == 0:
        return np.zeros(0, complex)
    b = np.asarray(B, float)[:, [mv_index]]
    c = np.asarray(C, float)[[cv_index], :]
    eig = np.linalg.eigvals(A)
    scale = max(1.0, float(np.max(np.abs(eig))))
    out = []
    for lam in eig[eig.real > UNSTABLE_TOLERANCE * scale]:
        M = lam * np.eye(n) - A
        # PBH: lam is uncontrollable when [lam I - A, b] loses rank, unobservable likewise.
        tol = 1e-8 * scale * n
        controllable = np.linalg.svd(np.hstack([M, b]), compute_uv=False)[-1] > tol
        observable = np.linalg.svd(np.vstack([M, c]), compute_uv=False)[-1] > tol
        if controllable and observable:
            out.append(lam)
    return np.array(out, complex)


def channel_origin_poles(linear, cv_index: int, mv_index: int) -> int:
    """Poles at the origin of the channel's minimal realization (``linear.channel(i, j)``, the
    analysis layer's :class:`~autoctl.analysis.linear.LinearModel`); 0 for a model without one."""
    channel = linear.channel(cv_index, mv_index) if hasattr(linear, "channel") else None
    if channel is None or channel.A.size == 0:
        return 0
    full = np.linalg.eigvals(np.atleast_2d(np.asarray(linear.A, float)))
    scale = max(1.0, float(np.max(np.abs(full), initial=0.0)))
    return int(np.sum(np.abs(np.linalg.eigvals(channel.A)) <= ORIGIN_TOLERANCE * scale))


def loop_structure(cv: str, mv: str, linear, cv_index: int, mv_index: int) -> LoopStructure:
    """PI or PID for the loop ``mv -> cv`` from its channel's unstable poles and poles at the origin."""
    poles = channel_unstable_poles(linear.A, linear.B, linear.C, cv_index, mv_index)
    origin = channel_origin_poles(linear, cv_index, mv_index)
    listed = tuple((float(p.real), float(p.imag)) for p in poles)
    if poles.size + origin >= PID_UNSTABLE_POLES:
        plural = "s" if poles.size > 1 else ""
        parts = ([f"{poles.size} unstable pole{plural} ({', '.join(f'{p.real:.4g}{p.imag:+.4g}j' for p in poles)} "
                  "per time unit)"] if poles.size else []) + ([f"{origin} pole(s) at the origin"] if origin else [])
        reason = (f"channel {mv}->{cv} has {' and '.join(parts)}: PI cannot stabilize it with margins, derivative "
                  "action is needed")
        return LoopStructure(cv, mv, "pid", reason, listed, origin)
    reason = ("PI (the default): the channel has " + ("no unstable pole" if poles.size == 0 else
              "one unstable pole, which PI can stabilize"))
    return LoopStructure(cv, mv, "pi", reason, listed)


def choose_structures(spec: ControllerSpec, linear, cv_names, mv_names) -> list[LoopStructure]:
    """PI or PID for each loop of ``spec`` from the linearization ``linear`` (A, B, C of the normalized plant)."""
    return [loop_structure(lp.cv, lp.mv, linear, list(cv_names).index(lp.cv), list(mv_names).index(lp.mv))
            for lp in spec.loops]


def second_order_channel(linear, cv_index: int, mv_index: int):
    """``(b1, b0, a1, a0)`` of the channel's transfer function after pole-zero cancellation, or None
    when it is not (at most) second order over second order with a strictly proper part."""
    from scipy.signal import ss2tf

    if np.asarray(linear.A).size == 0:
        return None
    num, den = ss2tf(np.asarray(linear.A, float), np.asarray(linear.B, float)[:, [mv_index]],
                     np.asarray(linear.C, float)[[cv_index], :], np.asarray(linear.D, float)[[cv_index]][:, [mv_index]])
    num = np.trim_zeros(np.where(np.abs(num[0]) > 1e-12 * np.max(np.abs(num[0]), initial=1.0), num[0], 0.0), "f")
    if num.size == 0:
        return None
    zeros, poles = list(np.roots(num)), list(np.roots(den))
    scale = max(1.0, max((abs(p) for p in poles), default=1.0))
    for z in list(zeros):  # cancel the modes the channel cannot see or move
        near = [k for k, p in enumerate(poles) if abs(p - z) <= 1e-6 * scale]
        if near:
            zeros.remove(z)
            poles.pop(near[0])
    if len(poles) != 2 or len(zeros) > 1:
        return None
    num_c = np.real(num[0] / den[0] * np.poly(zeros)) if zeros else np.array([num[0] / den[0]])
    den_c = np.real(np.poly(poles))
    b1, b0 = (0.0, float(num_c[0])) if num_c.size == 1 else (float(num_c[0]), float(num_c[1]))
    return b1, b0, float(den_c[1]), float(den_c[2])


def dominant_second_order_channel(linear, cv_index: int, mv_index: int):
    """``(b1, b0, a1, a0)`` of the channel's dominant second-order part, or None.

    For a channel of higher order (an unstable pair with a stable lag, an unstable pole with several
    lags): its minimal realization's (``linear.channel(i, j)``) two most critical poles are kept
    (unstable and integrating ones first, then the slowest stable ones; a complex pair together),
    ``b1 = 0`` and ``b0`` matches the channel's response far below every pole. What is left out acts
    like extra lag; the caller's score on the full sampled loop judges the result.
    """
    channel = linear.channel(cv_index, mv_index) if hasattr(linear, "channel") else None
    if channel is None or channel.A.shape[0] < 2:
        return None
    poles = np.linalg.eigvals(channel.A)
    scale = max(1.0, float(np.max(np.abs(poles))))
    tol = ORIGIN_TOLERANCE * scale
    order = sorted(range(poles.size), key=lambda k: (poles[k].real < -tol, abs(poles[k]) if poles[k].real < -tol
                                                                            else -poles[k].real))
    kept = [poles[order[0]]]
    if abs(kept[0].imag) > tol:
        kept.append(np.conj(kept[0]))
    else:
        second = next((poles[k] for k in order[1:] if abs(poles[k].imag) <= tol), None)
        if second is None:
            return None
        kept.append(second)
    den = np.real(np.poly(kept))
    nonzero = np.abs(poles[np.abs(poles) > tol])
    s0 = 1e-3 * float(nonzero.min()) if nonzero.size else 1e-3
    n = channel.A.shape[0]
    g = complex((channel.C @ np.linalg.solve(s0 * np.eye(n) - channel.A, channel.B))[0, 0] + channel.D[0, 0])
    b0 = float(np.real(g * np.polyval(den, s0)))
    if b0 == 0 or not math.isfinite(b0):
        return None
    return 0.0, b0, float(den[1]), float(den[2])


def third_order_channel(linear, cv_index: int, mv_index: int):
    """``(b0, a2, a1, a0)`` of a channel whose minimal realization is ``b0 / (s^3 + a2 s^2 + a1 s + a0)``
    (third order, no finite zero), or None."""
    channel = linear.channel(cv_index, mv_index) if hasattr(linear, "channel") else None
    if channel is None or channel.A.shape[0] != 3 or abs(float(channel.D[0, 0])) > 0:
        return None
    A, b, c = channel.A, channel.B[:, 0], channel.C[0]
    markov = [float(c @ b), float(c @ A @ b), float(c @ A @ A @ b)]
    scale = max(1.0, float(np.max(np.abs(np.linalg.eigvals(A)))))
    if abs(markov[2]) == 0 or any(abs(m) > 1e-9 * abs(markov[2]) * scale ** (k - 2) for k, m in enumerate(markov[:2])):
        return None  # a zero: relative degree below three
    den = np.real(np.poly(np.linalg.eigvals(A)))
    return markov[2], float(den[1]), float(den[2]), float(den[3])


#: Third-order channels: the triple pole's speed as fractions of ``a2 / 3``, the most a PID can
#: give three poles there (the closed-loop poles' sum is fixed at ``-a2`` under ideal PID).
THIRD_ORDER_SPEED_FRACTIONS = (0.3, 0.45, 0.6, 0.75, 0.9)


def third_order_placement_gains(b0: float, a2: float, a1: float, a0: float, w: float) -> tuple[float, float, float]:
    """Signed ``(Kp, Ki, Kd)`` of ideal PID placing ``b0 / (s^3 + a2 s^2 + a1 s + a0)``'s loop at
    ``(s + w)^3 (s + p)``, ``p = a2 - 3 w``.

    Under ideal PID the characteristic polynomial ``s^4 + a2 s^3 + (a1 + b0 Kd) s^2 + (a0 + b0 Kp) s
    + b0 Ki`` keeps its ``s^3`` coefficient: the four closed-loop poles sum to ``-a2`` (the plant's
    pole sum), so a stable loop needs ``a2 > 0``, and ``w < a2 / 3``.
    """
    p = a2 - 3.0 * w
    return (w ** 3 + 3 * w * w * p - a0) / b0, w ** 3 * p / b0, (3 * w * w + 3 * w * p - a1) / b0


def third_order_pid_condition(model) -> str | None:
    """Why no PID stabilizes the third-order channel ``model = (b0, a2, a1, a0)``, or None when one may.

    With ideal PID the closed-loop poles sum to ``-a2``; with the filter ``Tf`` the characteristic
    polynomial's ``s^4`` and ``s^3`` coefficients are ``1 + a2 Tf`` and ``a2 + a1 Tf``, which no gain
    changes: for ``a2 <= 0`` both are positive only if ``a2^2 < a1``, which real poles never satisfy
    (``a2^2 - a1 = (sum p^2 + (sum p)^2) / 2``). So the stable poles must be faster than the unstable
    ones together: for ``1 / ((s - a)(s - b)(s + c))``, ``c > a + b``.
    """
    b0, a2, a1, a0 = model
    if a2 > 0 or a2 * a2 < a1:
        return None
    return (f"its third-order channel's poles sum to {-a2:+.4g} per time unit (a2 = {a2:.4g} <= 0 in s^3 + a2 s^2 + "
            f"a1 s + a0, a1 = {a1:.4g}): no PID, filtered or not, stabilizes it (the closed-loop polynomial's two "
            "leading coefficients 1 + a2 Tf and a2 + a1 Tf are not both positive for any Tf). A PID can only where "
            "the stable poles are faster than the unstable ones together (a2 > 0): make the stable lag faster, "
            "measure the CV upstream of the lag, or give a controller of higher order (lead-lag) yourself")


def placement_gains(b1: float, b0: float, a1: float, a0: float, w: float) -> tuple[float, float, float]:
    """Signed ``(Kp, Ki, Kd)`` of ideal PID placing ``(b1 s + b0)/(s^2 + a1 s + a0)``'s loop at ``(s + w)^3``.

    The characteristic polynomial ``(1 + b1 Kd) s^3 + (a1 + b0 Kd + b1 Kp) s^2 + (a0 + b0 Kp + b1 Ki) s
    + b0 Ki`` is matched to ``(1 + b1 Kd) (s + w)^3``: three linear equations.
    """
    M = np.array([[b1, b0 - 3 * w * b1, 0.0],          # unknowns (Kp, Kd, Ki)
                  [b0, -3 * w * w * b1, b1],
                  [0.0, -w ** 3 * b1, b0]])
    rhs = np.array([3 * w - a1, 3 * w * w - a0, w ** 3])
    kp, kd, ki = np.linalg.solve(M, rhs)
    return float(kp), float(ki), float(kd)


def pid_loop_gains(choice: LoopStructure, linear, cv_names, mv_names, dt_control_s: float,
                   settling_time_max: float | None = None, score=None) -> dict:
    """The placement rule's PID for one loop: ``{"sign", "kp", "ki", "kd", "derivative_filter_s", "w",
    "phase_margin_deg"}``.

    Without ``score`` the triple pole is at :data:`PLACEMENT_SPEED_FACTOR` x the fastest unstable rate
    with ``N =`` :data:`DERIVATIVE_FILTER_N`. With ``score(sign, kp, ki, kd, tf) -> (stable, phase
    margin deg)`` (the sampled loop as the engine runs it; callers pass analysis.robustness) every
    speed of :data:`SPEED_FACTORS` and filter of :data:`FILTER_NS` is tried and the stable one with the
    largest phase margin kept, among those fast enough for the settling goal where any is: the sampled
    loop's margins depend on the control interval more than the continuous design shows.

    Raises:
        DesignError: the channel is not second order, the placement's gains have mixed signs, or no
            candidate is stable.
    """
    i, j = list(cv_names).index(choice.cv), list(mv_names).index(choice.mv)
    model = second_order_channel(linear, i, j)
    third = None if model is not None else third_order_channel(linear, i, j)
    if third is not None and third_order_pid_condition(third) is not None:
        raise DesignError(f"loop {choice.cv}<-{choice.mv}: {choice.reason}, but {third_order_pid_condition(third)}.")
    if model is None:  # higher order: place on the dominant part, the score checks the whole channel
        model = dominant_second_order_channel(linear, i, j)
    if model is None:
        raise DesignError(f"loop {choice.cv}<-{choice.mv}: {choice.reason}, but its channel is not second "
                          "order, so the PID placement rule has no model; give the controller spec's PID gains "
                          "yourself (a kd parameter and loops[i].derivative_filter_s).")
    # The reference rate: the fastest unstable pole; a double integrator's integrating rate where
    # the poles are at the origin (b0 / s^2: a unit step moves the output by 1 in sqrt(2 / |b0|)).
    rates = [abs(re) for re, _ in choice.unstable_poles] + ([math.sqrt(abs(model[1]) / 2.0)] if choice.origin_poles else [])
    fastest = max(rates, default=0.0)
    if not fastest > 0:
        raise DesignError(f"loop {choice.cv}<-{choice.mv}: {choice.reason}, but its second-order model "
                          f"{model} gives no rate to place the PID at; give the controller spec's PID gains yourself.")
    wanted = SETTLING_W_FACTOR / float(settling_time_max) if settling_time_max else 0.0
    if score is None:
        candidates = [(min(max(PLACEMENT_SPEED_FACTOR * fastest, wanted), MAX_W_DT / dt_control_s),
                       DERIVATIVE_FILTER_N, model)]
    else:
        candidates = [(f * fastest, n, model) for f in SPEED_FACTORS for n in FILTER_NS]
        if third is not None:  # the whole third-order channel placed too (its lag included), the score picks
            candidates += [(f * third[1] / 3.0, n, third) for f in THIRD_ORDER_SPEED_FRACTIONS for n in FILTER_NS]
    best, last_error = None, None
    for w, n, placed in candidates:
        kp, ki, kd = placement_gains(*placed, w) if placed is model else third_order_placement_gains(*placed, w)
        signs = {int(np.sign(v)) for v in (kp, ki, kd) if v != 0}
        if len(signs) != 1 or kp == 0 or kd == 0 or ki == 0 or not all(map(math.isfinite, (kp, ki, kd))):
            if placed is model:
                last_error = (f"the PID placement at w = {w:.4g} gives gains of mixed sign (Kp {kp:.4g}, Ki {ki:.4g}, "
                              f"Kd {kd:.4g})")
            continue
        sign = signs.pop()
        kp, ki, kd = abs(kp), abs(ki), abs(kd)
        tf = kd / kp / n
        stable, pm = (True, math.nan) if score is None else score(sign, kp, ki, kd, tf)
        if not stable:
            last_error = last_error or f"no placement speed gives a stable sampled loop at dt = {dt_control_s:g}"
            continue
        key = (w >= wanted, -math.inf if math.isnan(pm) else pm)
        if best is None or key > best[0]:
            best = (key, {"sign": sign, "kp": kp, "ki": ki, "kd": kd, "derivative_filter_s": tf, "w": w,
                          "filter_n": n, "phase_margin_deg": pm})
    if best is None:
        also = "" if third is None else (
            "; placed on the whole third-order channel (a2 = {:.4g}, a0 = {:.4g}) at (s + w)^3 (s + a2 - 3 w) neither: "
            "its stable lag is too slow against the unstable poles for a PID of one sign with margins".format(
                third[1], third[3]))
        raise DesignError(f"loop {choice.cv}<-{choice.mv}: {last_error}{also}; give the PID gains yourself, or a "
                          "shorter control interval (dt_control_s) for this unstable channel.")
    return best[1]


def with_structures(spec: ControllerSpec, linear, cv_names, mv_names, dt_control_s: float,
                    settling_time_max: dict | None = None, score=None) -> tuple[ControllerSpec, list[LoopStructure]]:
    """``spec`` with each loop :func:`choose_structures` marks PID converted, and the choices.

    A converted loop keeps its name scheme (``Kp_<cv>``, ``Ki_<cv>``, new ``Kd_<cv>``) and gets the
    placement rule's gains; its sign becomes the sign the placement needs (for an unstable process the
    steady-state gain's sign, which the PI convention uses, says nothing about the stabilizing
    direction). A spec without PID loops is returned unchanged (the same object).

    Raises:
        DesignError: a loop needs PID but its channel is not second order, or the placement gives
            gains of mixed signs (no PID with one loop sign can realize it).
    """
    choices = choose_structures(spec, linear, cv_names, mv_names)
    if all(c.structure == "pi" or i in spec.pid_loops for i, c in enumerate(choices)):
        return spec, [c if i not in spec.pid_loops else LoopStructure(c.cv, c.mv, "pid", c.reason + "; PID and its "
                      "gains from the controller spec", c.unstable_poles) for i, c in enumerate(choices)]
    loops = list(spec.loops)
    params = [p for p in spec.parameters]
    for index, choice in enumerate(choices):
        if index in spec.pid_loops:  # already PID (the controller-spec strategy chose it): kept as given
            choices[index] = LoopStructure(choice.cv, choice.mv, "pid", choice.reason + "; PID and its gains "
                                           "from the controller spec", choice.unstable_poles)
            continue
        if choice.structure != "pid":
            continue
        loop_score = None if score is None else (lambda *g, c=choice: score(c, *g))
        gains = pid_loop_gains(choice, linear, cv_names, mv_names, dt_control_s,
                               (settling_time_max or {}).get(choice.cv), loop_score)
        sign, kp, ki, kd, tf, w = (gains[k] for k in ("sign", "kp", "ki", "kd", "derivative_filter_s", "w"))
        loops, params = as_pid_loop(loops, params, index, sign, kp, ki, kd, tf)
        choices[index] = LoopStructure(choice.cv, choice.mv, "pid", choice.reason + (
            f"; initial gains by pole placement at a triple pole -{w:.4g} per time unit, Tf = Td/"
            f"{gains.get('filter_n', DERIVATIVE_FILTER_N):g} = {tf:.4g}, sign {sign:+d}, sampled-loop PM "
            f"{gains['phase_margin_deg']:.1f} deg"), choice.unstable_poles, choice.origin_poles)
    return rebuilt(spec, loops, params, choices), choices


def as_pid_loop(loops: list, params: list, index: int, sign: int, kp: float, ki: float, kd: float,
                tf: float, *, setpoint_weight_b: float = 1.0, setpoint_weight_c: float = 0.0) -> tuple[list, list]:
    """``(loops, params)`` with loop ``index`` made PID: sign, filter ``tf``, set-point weights and
    ``Kp/Ki/Kd_<cv>`` parameters at the given initial gains, each with the global range
    :data:`PID_GLOBAL_RANGE_FACTORS`."""
    old = loops[index]
    loops = list(loops)
    loops[index] = Loop(cv=old.cv, mv=old.mv, sign=sign, derivative_filter_s=tf, setpoint_weight_b=setpoint_weight_b,
                        setpoint_weight_c=setpoint_weight_c)
    lo, hi = PID_GLOBAL_RANGE_FACTORS
    kept = [p for p in params if p.loop != index]
    new = [ParameterSpec(name=f"{label}_{old.cv}", loop=index, kind=kind, initial=value, lower=value * lo,
                         upper=value * hi)
           for label, kind, value in (("Kp", "kp", kp), ("Ki", "ki", ki), ("Kd", "kd", kd))]
    return loops, kept + new


def rebuilt(spec: ControllerSpec, loops: list, params: list, choices: list[LoopStructure]) -> ControllerSpec:
    """``spec`` with new ``loops`` and ``params`` (sorted by loop, then in the laws' kind order), its
    rationale naming the PID loops; its feedforward, anti-windup, decoupler and valve-position loop kept."""
    params = sorted(params, key=lambda p: (p.loop, PARAMETER_KINDS.index(p.kind)))
    rationale = (spec.rationale + "; " if spec.rationale else "") + "PID on " + ", ".join(
        c.cv for c in choices if c.structure == "pid") + " (controller/structure.py)"
    return ControllerSpec(loops=loops, parameters=params, feedforward=list(spec.feedforward),
                          anti_windup=spec.anti_windup, decoupler=spec.decoupler,
                          valve_position=spec.valve_position, rationale=rationale)
