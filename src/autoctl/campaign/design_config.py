"""design()'s option rules as a campaign applies them, before any design starts.

Kept apart from :mod:`.adapter` (which runs a :class:`~autoctl.campaign.spec.DesignTask`) so that
:mod:`.spec` can check a campaign's options without importing the adapter back (no import circle).
"""

from __future__ import annotations

import inspect
from typing import Any


def _design_module():
    import importlib

    # the module, not the function the package re-exports under the same name
    return importlib.import_module("autoctl.orchestration.design")


def check_design_config(options: dict[str, Any], n_loops: int | None = None) -> None:
    """Validate design() options with design()'s own rules, before any design starts.

    With ``n_loops`` (the plant's CV count) the budget is checked against the fixed design points of
    at least one PI loop per CV (two gains each): a budget below that fails every design anyway.

    Raises:
        UserInputError: named by design()'s configuration (``budget``, ``n_mesh``, ...).
    """
    config_class = getattr(_design_module(), "DesignConfig", None)
    if config_class is None:  # a design() without a configuration object: check what we can
        from ..strategies.base import DesignOptions

        DesignOptions(preset=options.get("preset", "paper"))
        return
    config = config_class.from_options(options)
    if n_loops:
        config.tuning_config(dim=2 * n_loops)


def design_accepts(option: str) -> bool:
    """Whether the installed design() takes ``option`` (goals arrive with another issue)."""
    design_module = _design_module()

    config = getattr(design_module, "DesignConfig", None)
    if config is not None and option in getattr(config, "model_fields", {}):
        return True
    known = getattr(design_module, "_DESIGN_OPTIONS", ())
    return option in known or option in inspect.signature(design_module.design).parameters
