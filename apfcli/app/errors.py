"""The workflows' one exception type, in a module of its own so that the CLI can catch it without
importing the workflows (and their numerical dependencies) at start-up."""

from __future__ import annotations


class AppError(ValueError):
    """Bad input or usage found before anything runs (the CLI prints the text and exits 2)."""


class Interrupted(Exception):
    """Runs stopped by Ctrl-C or SIGTERM; ``signal_number`` says which (the CLI exits 128 + it)."""

    def __init__(self, signal_number: int):
        super().__init__(f"interrupted by signal {signal_number}")
        self.signal_number = signal_number
