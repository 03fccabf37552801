"""Orchestration: :func:`design`, its options (:class:`DesignConfig`), its stages and its result."""

from .config import DesignConfig
from .design import design
from .result import DesignResult

__all__ = ["DesignConfig", "DesignResult", "design"]
