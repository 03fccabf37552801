"""Helpers shared by tests: local fake servers and toy fixtures (importable as ``support``)."""
