"""Controller representation: the spec data model, safe feedforward expressions, the PI law."""

from .spec import AntiWindup, ControllerSpec, FeedforwardRule, Loop, ParameterSpec

__all__ = ["AntiWindup", "ControllerSpec", "FeedforwardRule", "Loop", "ParameterSpec"]
