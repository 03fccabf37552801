"""Controller representation: the spec data model, the control laws (:mod:`.laws`), the static
decoupler (:mod:`.decoupler`), safe feedforward expressions, and the engine's compiled step (:mod:`.pi`)."""

from .decoupler import StaticDecoupler
from .laws import PIDLoopSpec, PILoopSpec
from .spec import AntiWindup, AnyLoop, ControllerSpec, FeedforwardRule, Loop, ParameterSpec

__all__ = ["AntiWindup", "AnyLoop", "ControllerSpec", "FeedforwardRule", "Loop", "PIDLoopSpec", "PILoopSpec",
           "ParameterSpec", "StaticDecoupler"]
