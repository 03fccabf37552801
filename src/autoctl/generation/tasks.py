"""Generation tasks: the machine-readable spec of each module a backend must produce.

Each :class:`TaskSpec` names the target module, the upstream artifacts it reads as context, the
exact symbols it must export, the entry function the pipeline calls (with which upstream results as
arguments) and its budget (output tokens, repair attempts). The three tasks run in order; only
validated artifacts become context for later ones.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import UserInputError


@dataclass(frozen=True)
class TaskSpec:
    """One generation task.

    Attributes:
        name: task identifier (``"pairing"``, ``"controller_spec"``, ``"scenario"``).
        target_module: file name of the generated module.
        entry: the function the pipeline calls in the sandbox: ``entry(plant, *upstream results)``.
        exports: symbols the module must define at top level.
        reads: upstream tasks whose validated module and result are embedded as context, and whose
            results are passed to ``entry`` in this order.
        max_output_tokens: generation budget per attempt.
        max_attempts: attempts in all (the first plus repairs).
    """

    name: str
    target_module: str
    entry: str
    exports: tuple[str, ...]
    reads: tuple[str, ...] = ()
    max_output_tokens: int = 8000
    max_attempts: int = 6

    def __post_init__(self) -> None:
        if self.entry not in self.exports:
            raise UserInputError(f"TaskSpec({self.name}).entry", "the entry function must be one of the exports.")
        if self.max_attempts < 1:
            raise UserInputError(f"TaskSpec({self.name}).max_attempts", "must be at least 1.")
        if self.max_output_tokens < 1:
            raise UserInputError(f"TaskSpec({self.name}).max_output_tokens", "must be at least 1.")

    def with_budget(self, *, max_output_tokens: int | None = None, max_attempts: int | None = None) -> "TaskSpec":
        from dataclasses import replace

        return replace(
            self,
            max_output_tokens=self.max_output_tokens if max_output_tokens is None else max_output_tokens,
            max_attempts=self.max_attempts if max_attempts is None else max_attempts,
        )


PAIRING = TaskSpec("pairing", "pairing_strategy.py", "select_pairing", ("select_pairing",))
CONTROLLER_SPEC = TaskSpec(
    "controller_spec", "controller_strategy.py", "build_controller_spec", ("build_controller_spec",), ("pairing",)
)
SCENARIO = TaskSpec(
    "scenario", "scenario_strategy.py", "build_scenario", ("build_scenario",), ("pairing", "controller_spec")
)

#: The design tasks in execution order.
DESIGN_TASKS: tuple[TaskSpec, ...] = (PAIRING, CONTROLLER_SPEC, SCENARIO)
