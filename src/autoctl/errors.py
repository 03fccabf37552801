"""The exceptions autoctl raises, in one place.

Two kinds of failure are kept apart on purpose:

* a *user's* mistake (a malformed plant, a bad argument, a controller spec that does not fit the
  plant) raises a :class:`UserInputError` that names the offending field and says how to fix it;
* *generated* code that fails a check is not a user error: it is repair feedback
  (:class:`ArtifactRejected`) that goes back to the backend, and only when the repair budget is spent
  does it surface as a :class:`GenerationError`.

Simulation failures (blow-ups, guard violations) are neither: they are results
(``SimulationResult.failed``), never exceptions.
"""

from __future__ import annotations


class AutoctlError(Exception):
    """Base class of every error autoctl raises on purpose."""


class UserInputError(AutoctlError, ValueError):
    """A value supplied by the user is wrong.

    Args:
        field: dotted path of the offending field, e.g. ``"MODEL_METADATA.mvs[1].bounds"``.
        problem: what is wrong with it.
        fix: what the user should do instead (optional but strongly encouraged).
    """

    def __init__(self, field: str, problem: str, fix: str | None = None) -> None:
        self.field = field
        self.problem = problem
        self.fix = fix
        message = f"{field}: {problem}"
        if fix:
            message += f" Fix: {fix}"
        super().__init__(message)

    def __reduce__(self):  # keep the error picklable across process boundaries
        return (type(self), (self.field, self.problem, self.fix))


class RunFolderError(UserInputError):
    """The run folder (``--out``) cannot be used as asked: not writable, busy, or holding another run."""


class PlantContractError(UserInputError):
    """The source model or its ``MODEL_METADATA`` violates the plant contract."""


class SpecError(UserInputError):
    """A controller specification or scenario does not fit the plant."""


class ExpressionError(SpecError):
    """A feedforward expression uses something outside the safe expression language."""


class ExportError(UserInputError):
    """A design cannot be exported or run as asked: a failed run, a changed model, a wrong signal."""


class ScenarioError(AutoctlError):
    """A scenario cannot be built, e.g. a controlled variable never settles within the horizon."""


class DesignError(AutoctlError):
    """The method cannot serve this plant as set up (e.g. no decentralized PI stabilizes it); says why."""


class ArtifactRejected(AutoctlError):
    """A generated artifact failed one validation stage; the message is repair feedback.

    Args:
        stage: the check that failed (``"syntax"``, ``"policy"``, ``"exports"``, ``"sandbox"``,
            ``"timeout"``, ``"memory"``, ``"schema"``, ``"semantics"``).
        reason: a human-readable explanation that is sent back to the backend.
    """

    def __init__(self, stage: str, reason: str) -> None:
        self.stage = stage
        self.reason = reason
        super().__init__(f"[{stage}] {reason}")

    def __reduce__(self):
        return (type(self), (self.stage, self.reason))


class SandboxUnavailable(AutoctlError):
    """The sandbox could not run a module for reasons that are not the module's fault.

    E.g. the worker failed to start (interpreter or import error, memory limit too low for numpy)
    or ``make_context`` rejected the context spec. Not repair feedback: never sent to a backend.
    """


class GenerationError(AutoctlError):
    """A generation task exhausted its repair budget without a valid artifact."""


class ConformanceError(AutoctlError):
    """A plug-in (strategy, backend) breaks a contract :mod:`autoctl.conformance` checks.

    Args:
        check: the check's name (``"check_task"``), so the failing contract is found by name.
        problem: what the plug-in does and what the contract asks.
    """

    def __init__(self, check: str, problem: str) -> None:
        self.check, self.problem = check, problem
        super().__init__(f"{check}: {problem}")

    def __reduce__(self):
        return (type(self), (self.check, self.problem))


class BackendError(AutoctlError):
    """A backend failed to answer (transport error, provider error, exhausted retries)."""


class BackendAuthenticationError(BackendError):
    """The provider refused the credentials (HTTP 401/403). Never retried: a retry cannot fix a key."""


class BackendResponseError(BackendError):
    """The provider answered, but not with a readable completion (e.g. HTTP 200 with a malformed body).

    Never retried: a server that sends a broken body for a request tends to send it again, and each
    try may be billed.
    """


class BackendUnavailable(BackendError, ImportError):
    """A backend needs an optional dependency that is not installed."""


class NetworkBlockedError(BackendError):
    """A network request was attempted while requests are disabled (tests)."""


class GoalsError(UserInputError):
    """A design-goals document (``--goals FILE``, ``MODEL_METADATA["goals"]``, ``design(goals=...)``) is malformed."""
