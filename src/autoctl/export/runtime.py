"""The runtime controller: the tuned law as a stateful Python object, ``step(y, r, d) -> u``.

For embedding a design in a plant simulator or another tool::

    ctrl = autoctl.load_controller("runs/gas")        # or result.controller
    ctrl.reset()
    u = ctrl.step({"P": 1.0e6, "T": 573.15}, {"P": 1.02e6, "T": 573.15}, {"m_in": 100.0, "T_in": 293.15})

Call :meth:`RuntimeController.step` exactly once per control interval (``dt_control_s``, in the
model's time unit): the integrators advance by ``dt_control_s`` per call and feedforward rules that
use the time see ``k * dt_control_s`` at the ``k``-th call after :meth:`reset`. Every value is in the
plant's physical units (:attr:`RuntimeController.signals`). It evaluates the very CasADi function the
C and Structured Text exports are generated from (:mod:`autoctl.export.law`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..errors import ExportError
from .law import ControllerLaw, SignalPort

__all__ = ["RuntimeController", "load_controller"]


def load_controller(run_dir: str | Path, *, plant=None) -> "RuntimeController":
    """The tuned controller of a finished run folder, ready to :meth:`~RuntimeController.step`.

    ``plant`` (a :class:`~autoctl.plant.contract.PlantContract` or its model file) is needed only when
    the model the design ran on is no longer where the evidence says. A failed run is refused
    (:class:`~autoctl.errors.ExportError`).
    """
    from .run_folder import load_law

    return RuntimeController(load_law(run_dir, plant=plant))


class RuntimeController:
    """A stateful instance of a :class:`ControllerLaw` (see the module docstring)."""

    def __init__(self, law: ControllerLaw) -> None:
        self.law = law
        self._state: np.ndarray | None = None
        self._k = 0
        self.last_command: np.ndarray | None = None  # the unsaturated MVs of the last step

    @property
    def dt_control_s(self) -> float:
        return self.law.dt_control_s

    @property
    def signals(self) -> dict[str, tuple[SignalPort, ...]]:
        """The ports by argument: ``{"y": measurements, "r": set-points, "d": disturbances, "u": MVs}``."""
        law = self.law
        return {"y": law.measurements, "r": law.setpoints, "d": law.disturbances, "u": law.mvs}

    @property
    def state(self) -> np.ndarray | None:
        """The controller state (integrators, then PID filters); None before the first step."""
        return None if self._state is None else self._state.copy()

    def reset(self) -> None:
        """Forget the state: the next :meth:`step` starts the law afresh at time 0."""
        self._state, self._k, self.last_command = None, 0, None

    def step(self, y, r, d=None, *, as_dict: bool = False):
        """One control interval: measurements ``y``, set-points ``r``, disturbances ``d`` -> MVs ``u``.

        Each argument is a mapping by signal name (set-points by their CV's name, or ``<cv>_sp``) or
        a sequence in the plant's order (:attr:`signals`); ``d`` may be omitted only when the plant
        has no measured disturbance. Returns the applied MVs as an array (plant order), or a dict by
        MV name with ``as_dict=True``.
        """
        law = self.law
        y_vec = _vector("y", y, law.measurements)
        r_vec = _vector("r", r, law.setpoints, aliases={p.name: p.name[:-3] for p in law.setpoints})
        d_vec = _vector("d", () if d is None else d, law.disturbances)
        if self._state is None:
            self._state = np.asarray(law.start(y_vec, r_vec), float).reshape(-1)
        t = self._k * law.dt_control_s
        u, c_next, u_cmd = law.step(self._state, y_vec, r_vec, d_vec, t)
        self._state = np.asarray(c_next, float).reshape(-1)
        self._k += 1
        u = np.asarray(u, float).reshape(-1)
        self.last_command = np.asarray(u_cmd, float).reshape(-1)
        return {p.name: float(v) for p, v in zip(law.mvs, u)} if as_dict else u

    def __repr__(self) -> str:
        loops = ", ".join(f"{lp.cv}<-{lp.mv}" for lp in self.law.spec.loops)
        return (f"RuntimeController({self.law.name!r}, loops [{loops}], dt {self.law.dt_control_s:g} "
                f"{self.law.time_unit}, {'started' if self._state is not None else 'reset'})")


def _vector(argument: str, value, ports: Sequence[SignalPort], *, aliases: Mapping[str, str] | None = None) -> np.ndarray:
    """``value`` (mapping by name or ordered sequence) as a finite float vector in ``ports`` order."""
    names = [p.name for p in ports]
    aliases = aliases or {}
    if isinstance(value, Mapping):
        accepted = {n: n for n in names} | {alias: n for n, alias in aliases.items()}
        unknown = [k for k in value if k not in accepted]
        if unknown:
            raise ExportError(f"{argument}[{unknown[0]!r}]", f"is not a signal of this controller; {argument} takes "
                              f"{', '.join(names) or 'nothing'}.", "use the plant's channel names.")
        given = {accepted[k]: v for k, v in value.items()}
        missing = [n for n in names if n not in given]
        if missing:
            raise ExportError(f"{argument}[{missing[0]!r}]", "is missing.",
                              f"give every one of {', '.join(names)} at every step.")
        items = [given[n] for n in names]
    else:
        if isinstance(value, (str, bytes)):
            raise ExportError(argument, "must be numbers by signal name or in order, got a string.",
                              f"pass {{{', '.join(repr(n) + ': value' for n in names)}}}.")
        try:
            items = list(np.asarray(value, dtype=object).reshape(-1)) if not isinstance(value, list) else value
        except (TypeError, ValueError):
            raise ExportError(argument, f"must be numbers by signal name or in order, got {type(value).__name__}.",
                              f"pass values for {', '.join(names)}.") from None
        if len(items) != len(names):
            raise ExportError(argument, f"has {len(items)} values, the controller takes {len(names)} "
                              f"({', '.join(names) or 'none'}).", "pass one value per signal, in the plant's order.")
    out = np.empty(len(names))
    for i, (name, item) in enumerate(zip(names, items)):
        try:
            number = float(item)
        except (TypeError, ValueError):
            raise ExportError(f"{argument}[{name!r}]", f"must be a number, got {type(item).__name__}.",
                              f"pass the value in {ports[i].unit or 'the channel unit'}.") from None
        if isinstance(item, bool) or not math.isfinite(number):
            raise ExportError(f"{argument}[{name!r}]", f"must be a finite number, got {item!r}.",
                              "hold the last good measurement (or stop the loop) when a sensor fails; the "
                              "integrators would take the bad value in.")
        out[i] = number
    return out
