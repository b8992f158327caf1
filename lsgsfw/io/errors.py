"""Errors of the file readers: every message names the file and the problem."""

from __future__ import annotations

from pathlib import Path


class FormatError(ValueError):
    """A file exists but its content is not what the reader expects.

    The message always starts with the file's path, then says what is wrong.
    """

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")
