"""The static decoupler: a spec-level structure that mixes the loops' outputs before the MVs.

A decentralized controller gives each loop one MV. Where the loops interact strongly, a static
decoupler ``D`` (loops x loops, normalized coordinates) sits between the loops' outputs ``v`` (each
law's MV contribution, :mod:`autoctl.controller.laws`) and the paired MVs::

    u[loops[r].mv] = u_ff[loops[r].mv] + sum_c D[r][c] * v[c]        (then clipped to the bounds)

so loop ``c`` moves every paired MV, in the proportions of ``D``'s column ``c``. MVs without a loop
stay at their feedforward (nominal) value. The loops' laws, signs, gains and states are unchanged:
the loops are tuned on the decoupled plant ``G D`` as they would be on ``G``.

The inverse-based design (:func:`inverse_decoupler`) is ``D = G0^-1 diag(G0)``, with ``G0`` the
steady-state gain matrix of the paired square subsystem, rows in loop order (each loop's CV) and
columns in loop order (each loop's MV): ``G0 D = diag(G0)``, so at steady state each loop sees only
its own channel, with its own gain (its sign and its tuning rules stay valid), and no other loop.

Anti-windup with a decoupler (the engine, :mod:`autoctl.controller.pi`): a saturated MV is driven by
every loop whose column of ``D`` reaches it, so

* ``clamping`` freezes loop ``c``'s integrator while some saturated MV ``r`` is pushed further into
  its limit by that integrator: ``u_cmd[r]`` above its upper bound and ``D[r][c] * sign_c * e_c > 0``
  (the integrator grows ``v_c`` in the direction ``sign_c * e_c``, and ``D[r][c]`` carries that to MV
  ``r``), or below its lower bound and ``D[r][c] * sign_c * e_c < 0``. Loops that pull the MV back
  out of saturation keep integrating. With ``D = I`` this is the decentralized rule.
* ``back_calculation`` feeds back the saturation excess through ``D^-1``: the loop outputs that
  would give the applied MVs are ``v_sat = v + D^-1 (u_sat - u_cmd)``, and loop ``c`` bleeds its
  integrator by its own share ``(D^-1 (u_sat - u_cmd))[c]``. With ``D = I`` this is the
  decentralized rule.

Both need ``D`` invertible; :class:`StaticDecoupler` refuses a singular or non-finite matrix.

Public API: :class:`StaticDecoupler`, :func:`inverse_decoupler`, :func:`input_mixing`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

#: A decoupler matrix whose condition number is above this cannot be inverted reliably for the
#: back-calculation and the input disk margin (about 1e-4 of double precision's relative digits).
MAX_MATRIX_CONDITION = 1e12


class StaticDecoupler(BaseModel):
    """A static decoupler ``D`` of a controller spec (see the module docstring)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["static"] = "static"
    matrix: list[list[float]] = Field(description="D (loops x loops, normalized): u[loops[r].mv] += "
                                                  "sum_c matrix[r][c] * v_c, v_c loop c's output")
    description: str = Field(default="", description="how D was designed (for the report)")

    @field_validator("matrix")
    @classmethod
    def _square_finite_invertible(cls, matrix: list[list[float]]) -> list[list[float]]:
        n = len(matrix)
        if n == 0 or any(len(row) != n for row in matrix):
            raise ValueError(f"decoupler.matrix must be square (loops x loops), got rows of lengths "
                             f"{[len(row) for row in matrix]}")
        D = np.asarray(matrix, float)
        if not np.all(np.isfinite(D)):
            raise ValueError("decoupler.matrix: every entry must be finite")
        if np.linalg.cond(D) > MAX_MATRIX_CONDITION:
            raise ValueError("decoupler.matrix is singular: the loops' outputs could not be recovered from the "
                             "MVs (anti-windup needs D^-1); use D = G0^-1 diag(G0) of a non-singular G0, or no decoupler")
        return matrix

    @property
    def array(self) -> np.ndarray:
        """``D`` as a NumPy array (loops x loops)."""
        return np.asarray(self.matrix, float)

    def describe(self) -> str:
        """One line for the report: the matrix, rows and columns in loop order."""
        rows = "; ".join(", ".join(f"{v:.4g}" for v in row) for row in self.matrix)
        return f"static decoupler D = [{rows}]" + (f" ({self.description})" if self.description else "")


def inverse_decoupler(G0: np.ndarray) -> np.ndarray:
    """``D = G0^-1 diag(G0)`` of a square steady-state gain matrix ``G0`` (rows: the loops' CVs,
    columns: the loops' MVs, both in loop order), so that ``G0 D = diag(G0)``.

    Raises:
        ValueError: ``G0`` is not square, has a zero diagonal gain (a loop with no own gain) or is
            singular.
    """
    G0 = np.asarray(G0, float)
    if G0.ndim != 2 or G0.shape[0] != G0.shape[1]:
        raise ValueError(f"a decoupler needs the square gain matrix of the paired loops, got shape {G0.shape}")
    if np.any(np.diag(G0) == 0) or not np.all(np.isfinite(G0)):
        raise ValueError("a paired channel has no (finite) steady-state gain: the inverse decoupler is undefined")
    if not math.isfinite(np.linalg.cond(G0)) or np.linalg.cond(G0) > MAX_MATRIX_CONDITION:
        raise ValueError("the paired gain matrix is singular: the CVs cannot be decoupled")
    return np.linalg.solve(G0, np.diag(np.diag(G0)))


def input_mixing(decoupler: StaticDecoupler | None, loop_mvs: Sequence[str], mv_names: Sequence[str]) -> np.ndarray | None:
    """The plant-input map ``M`` (MVs x MVs, plant order) of a decoupler: ``u = M v`` with ``v`` a
    vector indexed like the MVs (loop ``c``'s output in the slot of its own MV), so that an analysis
    built for a decentralized controller ``K`` (MVs x CVs) closes ``M K``. Identity rows and columns
    for MVs without a loop; None without a decoupler (the decentralized case, left untouched)."""
    if decoupler is None:
        return None
    mv_names = list(mv_names)
    idx = [mv_names.index(mv) for mv in loop_mvs]
    M = np.eye(len(mv_names))
    M[np.ix_(idx, idx)] = decoupler.array
    return M
