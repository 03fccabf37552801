"""Campaigns: many designs (plants × presets × backends × seeds × budgets × goals × operating points) on Dask.

``spec`` (what to run), ``adapter`` (the one call of design()), ``execution`` (Dask tasks, skip and
resume), ``llm_limits`` (campaign-wide LLM concurrency and rate limit), ``results`` (the table),
``status`` (progress from the folder), ``report`` (summaries and figures), ``compare`` (evidence
equality ignoring timings). Dask is imported only when a campaign runs. docs/campaigns.md.
"""

from __future__ import annotations

from .spec import Campaign, DesignTask, load_campaign

__all__ = ["Campaign", "DesignTask", "load_campaign", "run_campaign"]


def __getattr__(name: str):
    if name == "run_campaign":
        from .execution import run_campaign

        return run_campaign
    raise AttributeError(f"module 'autoctl.campaign' has no attribute {name!r}")
