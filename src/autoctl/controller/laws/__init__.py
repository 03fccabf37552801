"""Control laws as objects: one module per law, registered here by structure name.

A law (:class:`ControlLaw`, :mod:`.base`) is one loop's controller: its tunable gains
(:class:`LawParameter`), its states, the discrete step the engine compiles (``casadi_step``), its
sampled or continuous state-space form (``state_space(dt, gains)``: a python-control ``StateSpace``
with inputs ``<cv>_sp``, ``<cv>``, output ``<mv>``), its error-feedback part for margins and
eigenvalues (``error_feedback``) and its description for the report.

    >>> from autoctl.controller.laws import law_class
    >>> law = law_class("pid")(sign=1, derivative_filter_s=0.1, cv="T", mv="Q")
    >>> law.state_names, [p.kind for p in law.parameters]
    (['I_T', 'F_T'], ['kp', 'ki', 'kd'])
    >>> sys = law.state_space(0.05, {"kp": 1.0, "ki": 0.5, "kd": 0.2})
    >>> sys.ninputs, sys.noutputs, sys.nstates, sys.dt
    (2, 1, 2, 0.05)

Adding a law: write ``controller/laws/<name>.py`` (a :class:`ControlLaw` subclass), add it to
:data:`LAWS` below, and test it (docs/architecture.md, "Adding a control law").

:func:`decentralized_feedback` assembles one law per loop into the decentralized MIMO controller
(MVs x CVs, error in) the analyses close around the plant.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .base import CasadiLawStep, ControlLaw, LawParameter, LoopSignals, LoopSpec, Matrices
from .cascade import CascadeLaw, CascadeLoopSpec
from .pi import PILaw, PILoopSpec
from .pi_leadlag import PILeadLagLaw
from .pid import PIDLaw, PIDLoopSpec

#: Every loop law by its structure name (the spec's loop discriminator).
LAWS: dict[str, type[ControlLaw]] = {law.structure: law for law in (PILaw, PIDLaw, PILeadLagLaw, CascadeLaw)}

__all__ = ["CascadeLaw", "CascadeLoopSpec", "CasadiLawStep", "ControlLaw", "LAWS", "LawParameter", "LoopSignals", "LoopSpec", "Matrices", "PIDLaw",
           "PIDLoopSpec", "PILaw", "PILoopSpec",
           "decentralized_feedback", "law_class", "state_layout"]


def law_class(structure: str) -> type[ControlLaw]:
    """The law registered as ``structure``; KeyError naming the known ones otherwise."""
    try:
        return LAWS[structure]
    except KeyError:
        raise KeyError(f"no control law {structure!r}; known: {sorted(LAWS)}") from None


def state_layout(laws: Sequence[ControlLaw]) -> list[tuple[int, int]]:
    """``(loop, slot)`` of each controller state of a spec, in the engine's order: every loop's first
    state (its integrator) in loop order, then every loop's second state, and so on."""
    depth = max((law.n_states for law in laws), default=0)
    return [(i, k) for k in range(depth) for i, law in enumerate(laws) if k < law.n_states]


def decentralized_feedback(loops: Sequence[tuple[ControlLaw, dict, int, int]], n_cv: int, n_mv: int,
                           dt: float | None, *, minimal: bool = False,
                           measurement_names: Sequence[str] = ()) -> Matrices:
    """The decentralized controller ``K`` (MVs x CVs, error ``e = r - y`` in) of ``loops``.

    ``loops`` are ``(law, gains, cv index, mv index)``; each law's :meth:`ControlLaw.error_feedback`
    sits in the row of its MV and the column of its CV. States in :func:`state_layout` order (by
    slot, then loop), ``minimal`` as in :meth:`ControlLaw.error_feedback`. A law with
    :attr:`~ControlLaw.measurement_inputs` (a cascade) reads the plant's secondary measurements: given
    their names (``measurement_names``, the plant's order) ``K`` has one more column per measurement,
    after the CVs', which takes its error from a zero set-point ``-m`` (close it on
    ``LinearModel.measured``).
    """
    parts = [law.error_feedback(gains, dt, minimal=minimal) for law, gains, _, _ in loops]
    order = sorted(((slot, i, row) for i, m in enumerate(parts) for row, slot in enumerate(m.state_slots)))
    n, n_in = len(order), n_cv + len(measurement_names)
    A, B, C, D = np.zeros((n, n)), np.zeros((n, n_in)), np.zeros((n_mv, n)), np.zeros((n_mv, n_in))
    position = {(i, row): k for k, (_, i, row) in enumerate(order)}
    for i, (m, (law, _, cv, mv)) in enumerate(zip(parts, loops)):
        columns = [cv] + [n_cv + _measurement_column(law, name, measurement_names) for name in law.measurement_inputs]
        rows = [position[(i, row)] for row in range(m.A.shape[0])]
        if rows:
            A[np.ix_(rows, rows)] = m.A
            B[np.ix_(rows, columns)] = m.B
            C[mv, rows] = m.C[0, :]
        D[mv, columns] = m.D[0, :]
    return Matrices(A, B, C, D)


def _measurement_column(law: ControlLaw, name: str, measurement_names: Sequence[str]) -> int:
    if name not in measurement_names:
        raise ValueError(f"the {law.structure} loop on {law.cv} reads the secondary measurement {name!r}, which is "
                         f"not among the measurements given ({list(measurement_names)}); pass the plant's "
                         "measurement names and close the controller on LinearModel.measured()")
    return list(measurement_names).index(name)
