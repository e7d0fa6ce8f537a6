"""The version of bladejax (one place; the checkpoint manifests record it)."""

__version__ = "0.1.0"
