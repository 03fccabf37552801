"""Which modes of the linearization the chosen loops cannot move, named, and what that means.

A decentralized loop set (each loop one CV measured, one MV moved) acts only on part of the plant:

* **uncontrollable** modes: no chosen MV moves them (a conserved total such as the summed volume of
  two tanks that only exchange liquid with each other: eigenvalue 0, left eigenvector ``[1, 1]``);
* **unobservable** modes: no chosen CV sees them;
* **decentralized fixed modes** (Wang & Davison, 1973): moved and seen by the loops as a whole, but by
  no decentralized controller of this pairing: ``λ`` is one when, for some split of the loops into
  those whose MV acts (``I``) and those whose CV is read (``J``), ``[[A - λI, B_I], [C_J, D_JI]]``
  loses rank (Anderson & Clements, *Automatica* 17, 1981).

Every such mode stays an eigenvalue of the closed loop whatever the gains. So stability is judged on
the rest (:func:`judged_eigenvalues`), and each fixed mode is reported by its eigenvalue and the state
combination it is (:class:`FixedMode`): a stable or marginal one (``Re λ = 0``: a conserved or
unreachable integrating quantity) is left as it is; an unstable one cannot be stabilized by this
loop set, and :meth:`ModeCensus.refusal` says so by name.

The decomposition itself is :func:`autoctl.analysis.linear.decompose_for_loops` (balanced, relative
rank decisions). Public API: :class:`FixedMode`, :class:`ModeCensus`, :func:`mode_census`,
:func:`judged_eigenvalues`.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .linear import LinearModel, RANK_RTOL, _balance, decompose_for_loops

#: Decentralized fixed modes are checked by enumerating the loop splits (2^loops of them) up to this
#: many loops; larger loop sets are reported as not checked.
MAX_LOOPS_FOR_DFM = 10
#: A mode counts as marginal (neither decaying nor growing) when ``|Re λ|`` is below this fraction
#: of the plant's fastest mode (or of 1 per time unit, whichever is larger).
MARGINAL_RTOL = 1e-9
#: A coefficient of a mode's state combination is named when at least this share of the largest.
NAMED_SHARE = 0.05


@dataclass(frozen=True)
class FixedMode:
    """One mode the loops cannot move: eigenvalue (1 / time unit), kind, and the states it is."""

    eigenvalue: complex
    kind: str  # "uncontrollable" | "unobservable" | "decentralized fixed"
    combination: str  # e.g. "V1 + V2", from the left (uncontrollable) or right eigenvector
    stability: str  # "stable" | "marginal" | "unstable"
    driven_by: tuple[str, ...] = ()  # measured disturbances that move an uncontrollable mode

    def describe(self) -> str:
        lam = _fmt(self.eigenvalue)
        what = {"uncontrollable": "no chosen MV moves it", "unobservable": "no chosen CV sees it",
                "decentralized fixed": "no decentralized controller of this pairing moves it"}[self.kind]
        tail = {"stable": "stable, left as it is", "marginal": "marginal (conserved or integrating), left as it is",
                "unstable": "UNSTABLE: no loop of this set can stabilize it"}[self.stability]
        drift = (f"; moved by the disturbance(s) {', '.join(self.driven_by)}, so it drifts while they are off nominal"
                 if self.driven_by and self.stability != "stable" else "")
        return f"{self.combination}: {self.kind} ({what}), eigenvalue {lam}, {tail}{drift}"

    def as_dict(self) -> dict:
        return {"eigenvalue": [float(self.eigenvalue.real), float(self.eigenvalue.imag)], "kind": self.kind,
                "combination": self.combination, "stability": self.stability, "driven_by": list(self.driven_by),
                "description": self.describe()}


@dataclass(frozen=True)
class ModeCensus:
    """The fixed modes of a loop set and the part of the plant the loops act on (``minimal``)."""

    fixed: tuple[FixedMode, ...]
    minimal: LinearModel
    dfm_checked: bool = True

    @property
    def unstable(self) -> tuple[FixedMode, ...]:
        return tuple(m for m in self.fixed if m.stability == "unstable")

    @property
    def judged_apart(self) -> bool:
        """Some fixed mode is marginal or unstable, so the closed loop's stability must be judged without it.

        Stable fixed modes (a disturbance's own lag, say) decay whatever the loops do; a loop set with
        only those is judged on the full closed loop, as it always was.
        """
        return any(m.stability != "stable" for m in self.fixed)

    @property
    def reduced(self) -> bool:
        """Some uncontrollable or unobservable mode was removed (``minimal`` is smaller than the plant)."""
        return any(m.kind != "decentralized fixed" for m in self.fixed)

    def refusal(self) -> str | None:
        """Why no controller on this loop set can be stable, naming the modes; None when one can."""
        if not self.unstable:
            return None
        names = "; ".join(m.describe() for m in self.unstable)
        return (f"the linearization has {len(self.unstable)} unstable mode(s) the chosen loops cannot reach: {names}. "
                "No tuning of these loops can stabilize it: add an MV that moves it (or a CV that sees it) to the "
                "model's mvs/cvs, pair differently, or stabilize it in the model (an inner loop) before designing.")

    def as_list(self) -> list[dict]:
        return [m.as_dict() for m in self.fixed]


def _fmt(v: complex) -> str:
    re = 0.0 if abs(v.real) < 1e-10 else v.real  # a conserved mode's rounding noise (1e-17) reads as 0
    return f"{re:.4g}" if abs(v.imag) < 1e-12 * max(1.0, abs(v)) else f"{re:.4g}{v.imag:+.4g}j"


def _combination(vector: np.ndarray, state_names) -> str:
    """``"h1 + 2 h2"``, ``"x1 - 0.5 x3"``: the vector's real direction, the first named coefficient 1."""
    v = np.asarray(vector, complex)
    k = int(np.argmax(np.abs(v)))
    v = np.real(v / v[k]) if abs(v[k]) > 0 else np.real(v)
    big = float(np.max(np.abs(v), initial=0.0)) or 1.0
    named = np.abs(v) >= NAMED_SHARE * big
    if named.any():
        v = v / v[int(np.argmax(named))]
    terms = []
    for name, c, keep in zip(state_names, v, named):
        if not keep:
            continue
        mag = "" if abs(abs(c) - 1.0) < 1e-6 else f"{abs(c):.3g} "
        sign = "-" if c < 0 else "+"
        terms.append((sign, mag + name))
    if not terms:
        return "(no state)"
    text = ("-" if terms[0][0] == "-" else "") + terms[0][1]
    for sign, term in terms[1:]:
        text += f" {sign} {term}"
    return text


def _stability(lam: complex, scale: float) -> str:
    tol = MARGINAL_RTOL * max(1.0, scale)
    return "unstable" if lam.real > tol else ("marginal" if lam.real >= -tol else "stable")


def _decentralized_fixed(lin: LinearModel, loops: list[tuple[int, int]]) -> list[complex]:
    """Eigenvalues of ``lin.A`` (already the loops' minimal part) that are decentralized fixed modes."""
    A = np.asarray(lin.A, float)
    n = A.shape[0]
    if n == 0 or not loops:
        return []
    T = _balance(A)
    Ab, Bb, Cb = A / T[:, None] * T[None, :], lin.B / T[:, None], lin.C * T[None, :]
    scale = max(float(np.linalg.norm(np.block([[Ab, Bb], [Cb, lin.D]]), 2)), 1e-300)
    out = []
    for lam in np.linalg.eigvals(A):
        for size in range(1, len(loops)):  # the full and empty splits are (un)controllability: done already
            found = False
            for acting in itertools.combinations(range(len(loops)), size):
                read = [k for k in range(len(loops)) if k not in acting]
                mvs, cvs = [loops[k][1] for k in acting], [loops[k][0] for k in read]
                M = np.block([[Ab - lam * np.eye(n), Bb[:, mvs]], [Cb[cvs, :], lin.D[np.ix_(cvs, mvs)]]])
                if np.linalg.svd(M, compute_uv=False)[n - 1] <= 1e3 * RANK_RTOL * scale:
                    found = True
                    break
            if found:
                out.append(complex(lam))
                break
    return out


def mode_census(lin: LinearModel, loops, *, state_names=None, disturbance_names=None) -> ModeCensus:
    """The :class:`ModeCensus` of ``lin`` for ``loops`` (``(cv_index, mv_index)`` pairs)."""
    loops = [(int(i), int(j)) for i, j in loops]
    n = lin.A.shape[0]
    names = list(state_names) if state_names is not None else [f"x{k}" for k in range(n)]
    dnames = list(disturbance_names) if disturbance_names is not None else [f"d{k}" for k in range(lin.Bd.shape[1])]
    eig_all = np.linalg.eigvals(lin.A) if n else np.zeros(0)
    scale = float(np.max(np.abs(eig_all), initial=0.0))
    part = decompose_for_loops(lin, [j for _, j in loops], [i for i, _ in loops])
    fixed = []
    for lam, w in part.uncontrollable:
        push = np.abs(np.asarray(w, complex) @ lin.Bd) if lin.Bd.size else np.zeros(0)
        top = float(np.max(np.abs(w), initial=0.0)) * max(float(np.max(np.abs(lin.Bd), initial=0.0)), 1e-300)
        driven = tuple(d for d, p in zip(dnames, push) if p > 1e-6 * top)
        fixed.append(FixedMode(lam, "uncontrollable", _combination(w, names), _stability(lam, scale), driven))
    for lam, v in part.unobservable:
        fixed.append(FixedMode(lam, "unobservable", _combination(v, names), _stability(lam, scale)))
    checked = len(loops) <= MAX_LOOPS_FOR_DFM
    if checked:
        for lam in _decentralized_fixed(part.minimal, loops):
            fixed.append(FixedMode(lam, "decentralized fixed", "a mode of the paired channels",
                                   _stability(lam, scale)))
    # Complex pairs once (the upper one), in eigenvalue order, for a readable report.
    fixed = [m for m in fixed if m.eigenvalue.imag >= -1e-12 * max(1.0, abs(m.eigenvalue))]
    fixed.sort(key=lambda m: (m.kind, -m.eigenvalue.real))
    return ModeCensus(tuple(fixed), part.minimal if not part.complete else lin, checked)


def judged_eigenvalues(eigenvalues_z: np.ndarray, census: ModeCensus, dt: float | None) -> np.ndarray:
    """The closed-loop eigenvalues stability is judged on: those of ``census.minimal``'s loop less one
    eigenvalue per marginal decentralized fixed mode (it sits on the boundary whatever the gains).

    ``eigenvalues_z`` are discrete (``dt`` given) or continuous (``dt=None``) eigenvalues of the loop
    built on ``census.minimal``; uncontrollable and unobservable modes are not in it at all.
    """
    eig = list(np.asarray(eigenvalues_z, complex))
    for mode in census.fixed:
        if mode.kind != "decentralized fixed" or mode.stability != "marginal" or not eig:
            continue
        target = np.exp(mode.eigenvalue * dt) if dt else mode.eigenvalue
        k = int(np.argmin([abs(e - target) for e in eig]))
        eig.pop(k)
        if abs(mode.eigenvalue.imag) > 0 and eig:  # its conjugate too
            k = int(np.argmin([abs(e - np.conj(target)) for e in eig]))
            eig.pop(k)
    return np.asarray(eig, complex)
