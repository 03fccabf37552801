"""A small math namespace that works on floats, NumPy arrays and CasADi symbols alike.

Source models are traced with CasADi symbols so the closed loop can be compiled. Plain arithmetic and
NumPy ufuncs (``np.sqrt``, ``np.exp``...) already trace; this namespace adds what does not trace on its
own, chiefly branches (``if_else`` instead of a Python ``if`` on a state) and ``fmin``/``fmax``::

    from autoctl.plant import symbolic_math as sm
    flow = sm.if_else(h > 0, a * sm.sqrt(2 * g * h), 0.0)
"""

from __future__ import annotations

import casadi as ca
import numpy as np

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


def _is_symbolic(*values) -> bool:
    return any(isinstance(v, _CASADI_TYPES) for v in values)


def _dispatch(name: str, numpy_fn, casadi_fn):
    def fn(*args):
        return casadi_fn(*args) if _is_symbolic(*args) else numpy_fn(*args)

    fn.__name__ = name
    fn.__doc__ = f"{name} for floats, arrays and CasADi symbols."
    return fn


sqrt = _dispatch("sqrt", np.sqrt, ca.sqrt)
exp = _dispatch("exp", np.exp, ca.exp)
log = _dispatch("log", np.log, ca.log)
sin = _dispatch("sin", np.sin, ca.sin)
cos = _dispatch("cos", np.cos, ca.cos)
tan = _dispatch("tan", np.tan, ca.tan)
tanh = _dispatch("tanh", np.tanh, ca.tanh)
fabs = _dispatch("fabs", np.abs, ca.fabs)
fmin = _dispatch("fmin", np.fmin, ca.fmin)
fmax = _dispatch("fmax", np.fmax, ca.fmax)
power = _dispatch("power", np.power, ca.power)


def if_else(condition, if_true, if_false):
    """``if_true`` where ``condition`` holds, else ``if_false`` (both branches are evaluated)."""
    if _is_symbolic(condition, if_true, if_false):
        return ca.if_else(condition, if_true, if_false)
    return np.where(condition, if_true, if_false)


__all__ = ["sqrt", "exp", "log", "sin", "cos", "tan", "tanh", "fabs", "fmin", "fmax", "power", "if_else"]
