"""The package version (read by pyproject.toml too: written once, here)."""

__version__ = "0.1.0"
