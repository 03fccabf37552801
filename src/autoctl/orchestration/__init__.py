"""Orchestration: the design entry point, :func:`design`, and what it returns."""

from .design import DesignResult, design

__all__ = ["DesignResult", "design"]
