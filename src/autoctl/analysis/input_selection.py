"""Which MV controls which CV when there are more MVs than CVs (input selection), and why.

A plant with spare MVs has many square subsystems a decentralized controller could use. Each
candidate (one MV per CV) is read from the gain matrix of the linearization (normalized units, the
matrix :func:`autoctl.analysis.timescales.linear_gain_matrices` gives), with every MV column scaled by
the room its actuator has around its nominal value (``min(u_nom - lower, upper - u_nom)`` in normalized
units, so an MV that sits on a bound offers no control):

* the candidate's best pairing is its RGA pairing (:func:`~.interaction.rga_pairing`); a candidate
  whose paired relative gains are not all positive, or whose Niederlinski index is not positive, is
  not admissible (a loop would change sign, or the loops are not integrity-stable);
* among the admissible candidates the one with the largest minimum singular value of the scaled
  subsystem wins (the most control authority in the worst direction: Skogestad & Postlethwaite,
  *Multivariable Feedback Control*, 2nd ed., §10.3, input selection by sigma_min); ties go to the
  paired relative gains closest to 1.

The MVs left out stay at their nominal values (a mid-ranging use of them is a later step). Pinned
pairs (``MODEL_METADATA.control.pairing``) are kept; only the other CVs are chosen. With more CVs than MVs the same reading, transposed, picks the CVs to control (output selection:
the subset of CVs with the largest minimum singular value of its rows); the others are monitored.
Public API: :func:`select_inputs`, :func:`select_outputs`.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from .interaction import niederlinski_index, relative_gain_array, rga_pairing

#: Up to this many MV subsets are enumerated; beyond, the MVs with the largest scaled gain per CV
#: are pre-selected (the evidence says so).
MAX_SUBSETS = 5000
#: Candidates listed in the evidence and shown to the pairing strategy.
LISTED_CANDIDATES = 6


def _candidate(G: np.ndarray, room: np.ndarray, cvs: list[int], mvs: tuple[int, ...], pinned: dict[int, int]):
    """One square candidate: ``(admissible, score, record)``; ``mvs`` in the order of ``cvs`` once paired."""
    sub = G[np.ix_(cvs, list(mvs))] * room[list(mvs)][None, :]
    sv = np.linalg.svd(sub, compute_uv=False) if sub.size else np.zeros(1)
    sigma = float(sv.min())
    record = {"mvs": list(mvs), "sigma_min": sigma}
    if not sigma > 1e-10 * float(sv.max()) or not math.isfinite(sigma):  # relative: units do not decide
        return False, None, record | {"why_not": "singular: some CV cannot be moved independently"}
    free = [k for k, i in enumerate(cvs) if i not in pinned]
    if len(cvs) == 1:
        order = [0]
    elif pinned:
        # Pinned pairs fixed: choose the rest by RGA among the permutations of the remaining MVs.
        best = None
        rga = relative_gain_array(sub)
        fixed = {k: list(mvs).index(pinned[i]) for k, i in enumerate(cvs) if i in pinned}
        rest = [c for c in range(len(mvs)) if c not in fixed.values()]
        for perm in itertools.permutations(rest):
            order = [0] * len(cvs)
            for k, c in fixed.items():
                order[k] = c
            for k, c in zip(free, perm):
                order[k] = c
            score = sum(abs(rga[k, order[k]] - 1.0) for k in range(len(cvs)))
            if best is None or score < best[0]:
                best = (score, order)
        order = best[1]
    else:
        order, _ = rga_pairing(sub)
    rga = relative_gain_array(sub) if len(cvs) > 1 else np.ones((1, 1))
    paired = [float(rga[k, order[k]]) for k in range(len(cvs))]
    ni = float(niederlinski_index(sub, order)) if len(cvs) > 1 else 1.0
    record |= {"pairing": [mvs[order[k]] for k in range(len(cvs))], "paired_rga": paired, "niederlinski_index": ni}
    if min(paired) <= 0:
        return False, None, record | {"why_not": "a paired relative gain is not positive"}
    if ni <= 0:
        return False, None, record | {"why_not": "Niederlinski index not positive (no integrity)"}
    return True, (sigma, -sum(abs(v - 1.0) for v in paired)), record


def select_inputs(G, cv_names, mv_names, *, mv_room=None, pinned: dict | None = None) -> dict:
    """The MV per CV for a plant with at least as many MVs as CVs (see the module docstring).

    Args:
        G: gains ``G[cv][mv]`` in normalized units.
        mv_room: per MV, the normalized room around its nominal (default 1 each).
        pinned: ``{cv: mv}`` pairs to keep.

    Returns:
        ``{"pairing": [mv index per cv], "spare_mvs": [names], "candidates": [...], "reason": str,
        "enumerated": int}``.

    Raises:
        ValueError: no admissible candidate (the reason lists the best ones and why they fail).
    """
    G = np.asarray(G, float)
    ny, nu = G.shape
    cv_names, mv_names = list(cv_names), list(mv_names)
    room = np.ones(nu) if mv_room is None else np.maximum(np.asarray(mv_room, float), 0.0)
    pin = {cv_names.index(cv): mv_names.index(mv) for cv, mv in (pinned or {}).items()}
    free_mvs = [j for j in range(nu) if j not in pin.values()]
    need = ny - len(pin)
    pool, note = free_mvs, ""
    if math.comb(len(free_mvs), need) > MAX_SUBSETS:
        # Pre-select per unpinned CV its strongest scaled MVs until the count is enumerable.
        scaled = np.abs(G) * room[None, :]
        keep = set()
        per = 1
        while True:
            keep = {j for i in range(ny) if i not in pin for j in
                    sorted(free_mvs, key=lambda j: -scaled[i, j])[:per]}
            if math.comb(len(keep) + 1, need) > MAX_SUBSETS or len(keep) == len(free_mvs):
                break
            per += 1
        pool = sorted(keep)
        note = f"; {len(free_mvs)} free MVs pre-selected to the {len(pool)} with the largest scaled gains"
    records, best = [], None
    for subset in itertools.combinations(pool, need):
        mvs = tuple(sorted(set(subset) | set(pin.values())))
        ok, score, record = _candidate(G, room, list(range(ny)), mvs, pin)
        record = record | {"mv_names": [mv_names[j] for j in record.get("pairing", mvs)]}
        records.append((ok, score, record))
        if ok and (best is None or score > best[0]):
            best = (score, record)
    ranked = sorted(records, key=lambda r: (r[0], r[2]["sigma_min"]), reverse=True)
    listed = [r[2] | {"admissible": r[0]} for r in ranked[:LISTED_CANDIDATES]]
    if best is None:
        raise ValueError("no subsystem of one MV per CV is admissible for decentralized control: " + "; ".join(
            f"{[mv_names[j] for j in r['mvs']]} ({r.get('why_not')}, sigma_min {r['sigma_min']:.3g})"
            for r in listed))
    chosen = best[1]
    pairing = list(chosen["pairing"])
    spare = [mv_names[j] for j in range(nu) if j not in pairing]
    runner = next((r for r in listed if r["admissible"] and r["mvs"] != chosen["mvs"]), None)
    reason = (f"input selection among {len(records)} square subsystems{note}: "
              + ", ".join(f"{cv_names[i]}<-{mv_names[pairing[i]]}" for i in range(ny))
              + f" has the largest scaled minimum singular value ({chosen['sigma_min']:.3g}"
              + (f" vs {runner['sigma_min']:.3g} for {runner['mv_names']}" if runner else "")
              + f"), paired relative gains {', '.join(f'{v:.3g}' for v in chosen['paired_rga'])}"
              + (f"; pinned: {', '.join(f'{c}<-{m}' for c, m in pinned.items())}" if pinned else "")
              + (f"; {', '.join(spare)} stay at their nominal values" if spare else "") + ".")
    return {"pairing": pairing, "spare_mvs": spare, "candidates": listed, "reason": reason,
            "enumerated": len(records)}


def select_outputs(G, cv_names, mv_names) -> dict:
    """The CVs to control when there are more CVs than MVs: ``{"controlled", "monitored", "reason",
    "candidates"}``; the subset of ``len(mv_names)`` CVs whose gain rows have the largest minimum singular
    value among those with an admissible pairing (input selection on ``G`` transposed)."""
    G = np.asarray(G, float)
    out = select_inputs(G.T, list(mv_names), list(cv_names))
    controlled = [cv_names[i] for i in sorted(out["pairing"])]
    monitored = [c for c in cv_names if c not in controlled]
    reason = (f"output selection among {out['enumerated']} sets of {len(mv_names)} CVs: {', '.join(controlled)} "
              f"controlled (largest minimum singular value of their gains, "
              f"{out['candidates'][0]['sigma_min']:.3g}); {', '.join(monitored)} monitored (measured and reported, "
              "not controlled). Set MODEL_METADATA.control.monitored_cvs to choose otherwise.")
    return {"controlled": controlled, "monitored": monitored, "reason": reason, "candidates": out["candidates"]}
