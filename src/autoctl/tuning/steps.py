"""What one BO round decided, recorded so that a resume can check its history without redoing every round.

A BO round of :func:`autoctl.tuning.tune` is a pure function of the evaluations before it, the
hyperparameters the previous round left (the warm start) and the round's seed. A :class:`TunerStep`
records its outcome: the hyperparameters after the fit (exact doubles: JSON's float repr round-trips)
and the proposed unit-cube candidates, with a SHA-256 over both. On resume, a round that is on file is
*taken* from the file (its hyperparameters become the next round's warm start, its proposal is checked
against the evaluation log's theta), except the rounds the resume *verifies*: the last round of the
history and ``ceil(log2(rounds))`` others drawn at random (:func:`rounds_to_verify`). A verified round
is recomputed from its recorded inputs and must reproduce the record bit for bit, or the history is
refused as it was when every round was recomputed. So a resume costs O(log n) rounds instead of n,
and an edited record that still fits the log's checksum chain is caught with a probability that grows
with the number of rounds edited (an edit that breaks the chain is caught always, by the log).
"""

from __future__ import annotations

import hashlib
import json
import math
import random
from collections.abc import Iterable

import numpy as np
from pydantic import BaseModel, ConfigDict

__all__ = ["TunerStep", "rounds_to_verify"]


class TunerStep(BaseModel):
    """One BO round: the surrogate's hyperparameters after it and the candidates it proposed.

    Attributes:
        index: the round, 0-based (the ``bo`` phase's ``step``).
        evaluations_before: how many evaluations the round's surrogate was trained on.
        refit: whether the round fitted the hyperparameters (or reused the previous round's).
        hyperparameters: name -> flat values of each hyperparameter tensor (float64).
        shapes: name -> the tensor's shape.
        proposal: ``q x d`` unit-cube candidates.
        sha256: hash of hyperparameters, shapes and proposal (:meth:`digest`).
    """

    # Constraint buffers hold infinite bounds: written as JSON's Infinity, read back exactly.
    model_config = ConfigDict(extra="forbid", frozen=True, ser_json_inf_nan="constants")

    index: int
    evaluations_before: int
    refit: bool
    hyperparameters: dict[str, list[float]]
    shapes: dict[str, list[int]]
    proposal: list[list[float]]
    sha256: str

    @staticmethod
    def digest(hyperparameters: dict, shapes: dict, proposal: list) -> str:
        text = json.dumps({"h": hyperparameters, "s": shapes, "p": proposal}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()

    @classmethod
    def build(cls, index: int, evaluations_before: int, refit: bool, state: dict, proposal: np.ndarray) -> "TunerStep":
        """From the run's hyperparameter tensors (``{name: torch.Tensor}``) and its ``q x d`` proposal."""
        values = {k: [float(v) for v in t.detach().reshape(-1).tolist()] for k, t in state.items()}
        shapes = {k: [int(n) for n in t.shape] for k, t in state.items()}
        rows = [[float(v) for v in row] for row in np.asarray(proposal, float)]
        return cls(index=index, evaluations_before=evaluations_before, refit=refit, hyperparameters=values,
                   shapes=shapes, proposal=rows, sha256=cls.digest(values, shapes, rows))

    def intact(self) -> bool:
        """Whether the record's hash matches its content."""
        return self.sha256 == self.digest(self.hyperparameters, self.shapes, self.proposal)

    def state(self) -> dict:
        """The hyperparameters as float64 tensors, ready for ``load_state_dict`` (the next warm start)."""
        import torch

        return {k: torch.tensor(v, dtype=torch.double).reshape(self.shapes[k]) for k, v in self.hyperparameters.items()}


def rounds_to_verify(n_rounds: int, verify: str | Iterable[int] = "log") -> frozenset[int]:
    """Which of the ``n_rounds`` recorded rounds a resume recomputes.

    ``"log"``: the last one and ``ceil(log2(n_rounds))`` others drawn with the system's randomness
    (not the run's seed: a forger must not know which rounds will be checked; the choice affects
    only how much is checked, never the result); ``"all"``: every round; or explicit round numbers.
    """
    if n_rounds <= 0:
        return frozenset()
    if verify == "all":
        return frozenset(range(n_rounds))
    if verify == "log":
        others = min(n_rounds - 1, math.ceil(math.log2(n_rounds)) if n_rounds > 1 else 0)
        return frozenset({n_rounds - 1, *random.SystemRandom().sample(range(n_rounds - 1), others)})
    return frozenset(int(r) for r in verify)
