"""The public API (autoctl/__init__.py): what users use is exported, lazily, and old names keep working."""

from __future__ import annotations

import subprocess
import sys

import autoctl

#: Names users wrote before the API grew (must keep resolving).
EARLIER = ["ClosedLoopEngine", "ControllerSpec", "DesignConfig", "DesignResult", "EngineSettings", "EvidenceRecord",
           "PairingStrategy", "Strategy", "StrategyContext", "design", "load_plant", "resolve_backend", "write_report"]
#: What a user writes or reads: goals, their own backend, results and margins, conformance checks.
ADDED = ["Backend", "ControlLaw", "DesignGoals", "GenerationRequest", "GenerationResponse", "GoalVerdict",
         "LoopMargins", "MarginRequirements", "RobustnessResult", "check_backend", "check_strategy"]


def test_every_public_name_resolves():
    for name in EARLIER + ADDED:
        assert name in autoctl.__all__ and getattr(autoctl, name) is not None, name
    assert autoctl.DesignGoals.__module__ == "autoctl.goals.spec"


def test_import_autoctl_stays_light():
    code = ("import sys, autoctl; heavy = [m for m in ('casadi', 'torch', 'litellm', 'matplotlib', 'control') "
            "if m in sys.modules]; assert not heavy, heavy")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
