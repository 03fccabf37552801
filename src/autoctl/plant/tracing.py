"""How a model's Python functions become CasADi functions: traced with symbols, or wrapped as a
numeric callback for a NumPy-only model (:class:`~autoctl.plant.contract.PlantContract` builds its
``rhs``, ``outputs`` and measurement functions with these)."""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np

from ..errors import PlantContractError


def trace_function(field_name, fn_name, fn, t, x, u, d, expected: int):
    """``fn(t, x, u, d)`` traced with CasADi symbols into a column of ``expected`` expressions; a
    :class:`~autoctl.errors.PlantContractError` naming ``field_name`` where it cannot be."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # CasADi's notice about NumPy ufuncs on symbols
            raw = fn(t, x, u, d)
        if isinstance(raw, (ca.SX, ca.MX)):
            expr = ca.reshape(raw, -1, 1) if raw.numel() else raw
        else:
            expr = ca.vertcat(*[ca.SX(e) if not isinstance(e, ca.SX) else e for e in np.asarray(raw, dtype=object).ravel()])
    except Exception as exc:
        raise PlantContractError(
            field_name,
            f"{fn_name} cannot be traced with CasADi symbols ({type(exc).__name__}: {exc}).",
            "write it with arithmetic, NumPy ufuncs or autoctl.plant.symbolic_math (no in-place array writes, "
            "no Python 'if' on values), or set MODEL_METADATA['symbolic'] = 'callback' for a NumPy-only model.",
        ) from None
    if expr.shape != (expected, 1):
        raise PlantContractError(field_name, f"{fn_name} traced to shape {expr.shape}, expected ({expected}, 1).")
    return expr


class NumericCallback(ca.Callback):
    """Wraps a NumPy-only model function ``fn(t, x, u, d)`` as a CasADi function (no derivatives)."""

    def __init__(self, name: str, fn, sizes: tuple[int, int, int], n_out: int) -> None:
        ca.Callback.__init__(self)
        self._fn = fn
        self._sizes = (1,) + tuple(sizes)
        self._n_out = n_out
        self.construct(name, {"enable_fd": True})

    def get_n_in(self):
        return 4

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self._sizes[i], 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self._n_out, 1)

    def eval(self, args):
        t, x, u, d = (np.asarray(a, float).ravel() for a in args)
        with np.errstate(all="ignore"):
            out = np.asarray(self._fn(float(t[0]), x, u, d), dtype=float).reshape(-1)
        return [ca.DM(out)]
