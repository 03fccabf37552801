"""Toy plants and source-model writers shared by the tests.

Every toy plant is a real source-model *file* (written into a test's ``tmp_path``), so the tests go
through the same path a user's model does: import, metadata parsing, contract checks, tracing.

* :func:`write_model` writes any metadata dict and function bodies; malformed-metadata tests start
  from a valid metadata dict (:func:`first_order_metadata`), break one entry and write it.
* :func:`write_first_order` — a 1x1 first-order lag with one measured disturbance, where every
  number is known analytically (steady state ``x = K u + d``).
* :func:`write_linear_plant` — an N x N linear plant (decoupled or coupled) with *no* disturbances.
* :func:`write_numpy_only_plant` — a model that only works on NumPy arrays (in-place writes), so it
  cannot be traced with CasADi symbols; it needs ``"symbolic": "callback"``.

Example:
    >>> path = write_first_order(tmp_path)                     # doctest: +SKIP
    >>> plant = load_plant(path)                               # doctest: +SKIP
"""

from __future__ import annotations

import copy
import importlib.util
import textwrap
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
EXAMPLES = REPO / "examples"
GAS_PREHEATER = EXAMPLES / "gas_preheater" / "gas_preheater_model.py"
#: The short gas-preheater design the session fixture ``gas_run`` runs (tests/conftest.py); a test that
#: designs another form of the same plant (its FMU) with these options compares against it.
SHORT_DESIGN = {"backend": "template", "seed": 0, "budget": 10, "n_mesh": 0}
QUADRUPLE_TANK = EXAMPLES / "quadruple_tank" / "quadruple_tank_model.py"

_HEADER = """\
# Written by tests/support/plants.py.
from math import inf, nan
import numpy as np
from autoctl.plant import symbolic_math as sm
"""


def write_model(
    directory: Path,
    metadata: dict | None,
    *,
    rhs: str,
    outputs: str,
    filename: str = "model.py",
    rhs_args: str = "t, x, u, d",
    outputs_args: str = "t, x, u, d",
    preamble: str = "",
) -> Path:
    """Write a source-model file and return its path.

    Args:
        directory: where to write (a test's ``tmp_path``).
        metadata: the ``MODEL_METADATA`` dict (written with ``repr``; ``nan``/``inf`` are defined in
            the file); ``None`` writes a module without ``MODEL_METADATA``.
        rhs, outputs: bodies of ``rhs(...)`` and ``outputs(...)`` (any indentation).
        rhs_args, outputs_args: their parameter lists, to write a wrong signature on purpose.
        preamble: module-level code placed before the functions (constants, helpers).
    """
    parts = [_HEADER, textwrap.dedent(preamble)]
    parts.append(f"def rhs({rhs_args}):\n" + textwrap.indent(textwrap.dedent(rhs).strip(), "    ") + "\n")
    parts.append(f"def outputs({outputs_args}):\n" + textwrap.indent(textwrap.dedent(outputs).strip(), "    ") + "\n")
    if metadata is not None:
        parts.append(f"MODEL_METADATA = {metadata!r}\n")
    path = Path(directory) / filename
    path.write_text("\n\n".join(parts))
    return path


# ---------------------------------------------------------------------- 1x1 first-order lag
#: dx/dt = (K u + d - x) / tau, y = x; gain K, time constant tau (s).
FIRST_ORDER_GAIN = 2.0
FIRST_ORDER_TAU_S = 5.0
FIRST_ORDER_U_NOM = 3.0
FIRST_ORDER_D_NOM = 1.0
FIRST_ORDER_X_NOM = FIRST_ORDER_GAIN * FIRST_ORDER_U_NOM + FIRST_ORDER_D_NOM  # 7.0, the steady state

FIRST_ORDER_RHS = f"return [({FIRST_ORDER_GAIN} * u[0] + d[0] - x[0]) / {FIRST_ORDER_TAU_S}]"
FIRST_ORDER_OUTPUTS = "return [x[0]]"


def first_order_metadata(**top_level) -> dict:
    """A valid MODEL_METADATA of the 1x1 lag (a fresh dict; ``top_level`` overrides top-level keys)."""
    meta = {
        "name": "first_order",
        "description": "1x1 first-order lag with an additive measured disturbance.",
        "functions": {"rhs": "rhs", "outputs": "outputs"},
        "time_unit": "s",
        "states": [{"name": "x", "unit": "m", "nominal": FIRST_ORDER_X_NOM, "lower": 0.0}],
        "mvs": [
            {"name": "u", "unit": "m", "nominal": FIRST_ORDER_U_NOM, "bounds": [0.0, 10.0],
             "normalization": {"kind": "minmax"}},
        ],
        "cvs": [
            {"name": "y", "unit": "m", "nominal": FIRST_ORDER_X_NOM,
             "normalization": {"kind": "nominal_centered", "span": 2.0}},
        ],
        "disturbances": [
            {"name": "w", "unit": "m", "nominal": FIRST_ORDER_D_NOM, "bounds": [-5.0, 5.0],
             "normalization": {"kind": "nominal_centered", "span": 1.0}},
        ],
        "constants": {"gain": FIRST_ORDER_GAIN, "tau": FIRST_ORDER_TAU_S},
    }
    meta.update(copy.deepcopy(top_level))
    return meta


def write_first_order(directory: Path, metadata: dict | None = None, **kwargs) -> Path:
    """Write the 1x1 lag (optionally with changed metadata or function bodies) and return its path."""
    kwargs.setdefault("rhs", FIRST_ORDER_RHS)
    kwargs.setdefault("outputs", FIRST_ORDER_OUTPUTS)
    return write_model(directory, first_order_metadata() if metadata is None else metadata, **kwargs)


# ---------------------------------------------------------------------- a disturbance faster than the MV
def write_fast_disturbance(directory: Path, tau_u: float = 5.0, tau_d: float = 1.0) -> Path:
    """``y = x_u + x_d``: ``x_u`` lags the MV ``u`` with ``tau_u``, ``x_d`` the measured disturbance ``w``
    with ``tau_d`` (unit gains, everything nominal-centred with span 1, seconds). The ideal feedforward
    is ``-(tau_u s + 1) / (tau_d s + 1)``: a lead-lag (controller/laws/pi_leadlag.py)."""
    span = {"normalization": {"kind": "nominal_centered", "span": 1.0}}
    meta = {"name": "fast_disturbance", "functions": {"rhs": "rhs", "outputs": "outputs"}, "time_unit": "s",
            "states": [{"name": "x_u", "nominal": 0.0}, {"name": "x_d", "nominal": 0.0}],
            "mvs": [{"name": "u", "nominal": 0.0, "bounds": [-10.0, 10.0], **span}],
            "cvs": [{"name": "y", "nominal": 0.0, **span}],
            "disturbances": [{"name": "w", "nominal": 0.0, "bounds": [-5.0, 5.0], **span}]}
    return write_model(directory, meta, filename="fast_disturbance.py",
                       rhs=f"return [(u[0] - x[0]) / {tau_u}, (d[0] - x[1]) / {tau_d}]", outputs="return [x[0] + x[1]]")


# ---------------------------------------------------------------------- N x N linear plant
def linear_plant_matrices(n: int = 3, coupling: float = 0.2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``A`` (stable, diagonal ``-(i+1)`` plus ``coupling`` off the diagonal), ``u_nom`` and ``x_nom``.

    ``dx/dt = A x + u``; the steady state is ``x_nom = -A^{-1} u_nom``. ``coupling=0`` is decoupled.
    """
    a = coupling * (np.ones((n, n)) - np.eye(n)) - np.diag(np.arange(1.0, n + 1.0))
    u_nom = np.arange(1.0, n + 1.0)
    x_nom = np.linalg.solve(-a, u_nom)
    return a, u_nom, x_nom


def write_linear_plant(directory: Path, n: int = 3, coupling: float = 0.2, filename: str = "linear.py") -> Path:
    """An n x n plant ``dx/dt = A x + u``, ``y = x`` with no disturbances (``d`` is empty)."""
    a, u_nom, x_nom = linear_plant_matrices(n, coupling)
    meta = {
        "name": f"linear_{n}x{n}",
        "functions": {"rhs": "rhs", "outputs": "outputs"},
        "states": [{"name": f"x{i}", "nominal": float(x_nom[i])} for i in range(n)],
        "mvs": [{"name": f"u{i}", "nominal": float(u_nom[i]), "bounds": [-20.0, 20.0]} for i in range(n)],
        "cvs": [
            {"name": f"y{i}", "nominal": float(x_nom[i]), "normalization": {"kind": "nominal_centered", "span": 1.0}}
            for i in range(n)
        ],
        "disturbances": [],
    }
    return write_model(
        directory,
        meta,
        preamble=f"A = {a.tolist()!r}\nN = {n}\n",
        # Plain sums over list entries: traces with CasADi symbols and runs on NumPy arrays.
        rhs="return [sum(A[i][j] * x[j] for j in range(N)) + u[i] for i in range(N)]",
        outputs="return [x[i] for i in range(N)]",
        filename=filename,
    )


# ---------------------------------------------------------------------- NumPy-only (not traceable)
NUMPY_ONLY_RHS = """
dx = np.zeros(1)
dx[0] = (2.0 * u[0] + d[0] - x[0]) / 5.0   # in-place write: a CasADi symbol cannot go in a float array
return dx
"""
NUMPY_ONLY_OUTPUTS = """
y = np.empty(1)
y[0] = x[0]
return y
"""


def write_numpy_only_plant(directory: Path, symbolic: str | None = None, filename: str = "numpy_only.py") -> Path:
    """The 1x1 lag written with in-place array writes; ``symbolic="callback"`` makes it loadable."""
    meta = first_order_metadata(name="numpy_only")
    if symbolic is not None:
        meta["symbolic"] = symbolic
    return write_model(directory, meta, rhs=NUMPY_ONLY_RHS, outputs=NUMPY_ONLY_OUTPUTS, filename=filename)


# ---------------------------------------------------------------------- example modules and specs
def import_fresh(path: Path):
    """Import a source-model file as a new, private module object (not registered in sys.modules).

    Tests may change the returned module's ``MODEL_METADATA`` without affecting any other test.
    """
    spec = importlib.util.spec_from_file_location(f"fresh_{Path(path).stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def gas_preheater_spec_dict(**top_level) -> dict:
    """A valid decentralized PI spec of the gas preheater (a fresh dict).

    Loops P <- m_out (sign -1: more outflow, less pressure) and T <- Q (sign +1), the paper's initial
    gains (Kp, Ki) = (1.0, 0.001), and the steady-state feedforward rules ``m_out = m_in`` and
    ``Q = m_in c_p (T_sp - T_in)``, which reproduce the nominal MVs at the nominal point.
    """
    spec = {
        "loops": [{"cv": "P", "mv": "m_out", "sign": -1}, {"cv": "T", "mv": "Q", "sign": 1}],
        "parameters": [
            {"name": "kp_P", "loop": 0, "kind": "kp", "initial": 1.0, "lower": 0.0, "upper": 10.0},
            {"name": "ki_P", "loop": 0, "kind": "ki", "initial": 0.001, "lower": 0.0, "upper": 1.0},
            {"name": "kp_T", "loop": 1, "kind": "kp", "initial": 1.0, "lower": 0.0, "upper": 10.0},
            {"name": "ki_T", "loop": 1, "kind": "ki", "initial": 0.001, "lower": 0.0, "upper": 1.0},
        ],
        "feedforward": [
            {"mv": "m_out", "expression": "m_in", "description": "outflow follows inflow"},
            {"mv": "Q", "expression": "m_in*c_p*(T_sp - T_in)", "description": "steady-state energy balance"},
        ],
        "anti_windup": {"kind": "clamping"},
    }
    spec.update(copy.deepcopy(top_level))
    return spec


# ---------------------------------------------------------------------- linear state space (any A, B, C)
def write_state_space(directory: Path, A, B, C, *, time_unit: str = "s", name: str = "state_space",
                      u_half_range: float = 1.0, span: float = 1.0, filename: str | None = None,
                      state_bounds: tuple | None = None) -> Path:
    """``dx/dt = A x + B (u - u_nom)``, ``y = y_nom + C x`` around ``x = 0`` (stable or not), no disturbances.

    MVs are minmax-normalized over ``u_nom ± u_half_range`` (``u_nom = 0``), CVs nominal-centered with
    ``span``, so the normalized gain is ``G_physical * u_half_range / span``.
    """
    A, B, C = (np.atleast_2d(np.asarray(M, float)) for M in (A, B, C))
    nx, nu, ny = A.shape[0], B.shape[1], C.shape[0]
    lo, hi = state_bounds if state_bounds is not None else (None, None)
    meta = {
        "name": name,
        "functions": {"rhs": "rhs", "outputs": "outputs"},
        "time_unit": time_unit,
        "states": [{"name": f"x{i}", "nominal": 0.0, "lower": lo, "upper": hi} for i in range(nx)],
        "mvs": [{"name": f"u{j}", "nominal": 0.0, "bounds": [-u_half_range, u_half_range]} for j in range(nu)],
        "cvs": [{"name": f"y{i}", "nominal": 1.0, "normalization": {"kind": "nominal_centered", "span": span}}
                for i in range(ny)],
        "disturbances": [],
    }
    return write_model(
        directory, meta,
        preamble=f"A = {A.tolist()!r}\nB = {B.tolist()!r}\nC = {C.tolist()!r}\n",
        rhs=f"return [sum(A[i][k] * x[k] for k in range({nx})) + sum(B[i][j] * u[j] for j in range({nu})) "
            f"for i in range({nx})]",
        outputs=f"return [1.0 + sum(C[i][k] * x[k] for k in range({nx})) for i in range({ny})]",
        filename=filename or f"{name}.py",
    )
def load_error(source, **kwargs):
    """The :class:`PlantContractError` that loading ``source`` raises (the test fails if none is)."""
    import pytest

    from autoctl.errors import PlantContractError
    from autoctl.plant import load_plant

    with pytest.raises(PlantContractError) as info:
        load_plant(source, **kwargs)
    return info.value


#: A strongly interacting 2x2 whose rows share one lag: ``G(s) = B / (s + 1)`` (RGA 2.29, condition
#: number 7), so the static decoupler ``B^-1 diag(B)`` decouples it at every frequency.
INTERACTING_B = [[2.0, 1.5], [1.5, 2.0]]


def write_interacting_2x2(directory: Path, *, u_half_range: float = 1.0, span: float = 1.0) -> Path:
    """:data:`INTERACTING_B` as a state-space model file (``x' = -x + B u``, ``y = 1 + x``)."""
    return write_state_space(directory, [[-1.0, 0.0], [0.0, -1.0]], INTERACTING_B, [[1.0, 0.0], [0.0, 1.0]],
                             name="interacting_2x2", u_half_range=u_half_range, span=span)


def two_loop_pi_spec(kp=(0.5, 0.5), ki=(0.4, 0.4), *, decoupler=None, anti_windup: str = "clamping") -> dict:
    """PI on y0 <- u0 and y1 <- u1 (sign +1) of :func:`write_interacting_2x2`, optionally with a decoupler matrix."""
    params = []
    for i in range(2):
        params += [{"name": f"Kp_y{i}", "loop": i, "kind": "kp", "initial": kp[i], "lower": 0.0, "upper": 100.0},
                   {"name": f"Ki_y{i}", "loop": i, "kind": "ki", "initial": ki[i], "lower": 0.0, "upper": 100.0}]
    spec = {"loops": [{"cv": f"y{i}", "mv": f"u{i}", "sign": 1, "structure": "pi"} for i in range(2)],
            "parameters": params, "anti_windup": {"kind": anti_windup}}
    if decoupler is not None:
        spec["decoupler"] = {"kind": "static", "matrix": [list(map(float, row)) for row in decoupler]}
    return spec


#: The trim heater example (1 CV, a fast small trim heater and a slow steam valve): mid-ranging's plant.
TRIM_HEATER = Path(__file__).resolve().parents[2] / "examples" / "trim_heater" / "trim_heater_model.py"


def mid_ranging_spec(*, kp_v: float | None = 0.05, ki_v: float = 0.01, anti_windup: str = "clamping", **vp) -> dict:
    params = [{"name": "Kp_T_tank", "loop": 0, "kind": "kp", "initial": 3.0, "lower": 0.0, "upper": 100.0},
              {"name": "Ki_T_tank", "loop": 0, "kind": "ki", "initial": 3.0, "lower": 0.0, "upper": 100.0},
              {"name": "Ki_vp", "loop": 1, "kind": "ki", "initial": ki_v, "lower": 0.0, "upper": 1.0}]
    if kp_v is not None:
        params.append({"name": "Kp_vp", "loop": 1, "kind": "kp", "initial": kp_v, "lower": 0.0, "upper": 1.0})
    return {"loops": [{"structure": "pi", "cv": "T_tank", "mv": "Q_trim", "sign": 1}], "parameters": params,
            "anti_windup": {"kind": anti_windup},
            "valve_position": {"fast_mv": "Q_trim", "slow_mv": "u_steam", "sign": -1, **vp}}
