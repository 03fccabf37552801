"""From the design to the plant floor: the tuned controller as a runtime object, python-control
systems, C source and IEC 61131-3 Structured Text, all from one law (:mod:`autoctl.export.law`).

See docs/export.md.
"""

from .law import ControllerLaw, SignalPort
from .run_folder import load_law
from .runtime import RuntimeController, load_controller

__all__ = ["ControllerLaw", "RuntimeController", "SignalPort", "load_controller", "load_law"]
