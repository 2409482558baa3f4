"""How stages report progress: a callback the CLI turns into lines on stderr."""

from __future__ import annotations

from typing import Callable

Progress = Callable[[str, int, int], None]
"""Called with a stage's name, the steps done and the steps in all."""


def quiet(stage: str, done: int, total: int) -> None:
    """A progress callback that reports nothing."""
