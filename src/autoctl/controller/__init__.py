"""Controller representation: the spec data model, the control laws (:mod:`.laws`), safe feedforward
expressions, and the engine's compiled step (:mod:`.pi`)."""

from .laws import PIDLoopSpec, PILoopSpec
from .spec import AntiWindup, AnyLoop, ControllerSpec, FeedforwardRule, Loop, ParameterSpec

__all__ = ["AntiWindup", "AnyLoop", "ControllerSpec", "FeedforwardRule", "Loop", "PIDLoopSpec", "PILoopSpec",
           "ParameterSpec"]
