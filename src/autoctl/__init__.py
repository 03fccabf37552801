"""autoctl: from a dynamic process model to a tuned, validated multi-loop controller."""

__version__ = "0.1.0"
