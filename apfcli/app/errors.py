"""The workflows' one exception type, in a module of its own so that the CLI can catch it without
importing the workflows (and their numerical dependencies) at start-up."""

from __future__ import annotations


class AppError(ValueError):
    """Bad input or usage found before anything runs (the CLI prints the text and exits 2)."""
