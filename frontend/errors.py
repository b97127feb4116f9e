"""The project's own error for bad input: one line naming the file and the problem."""

from __future__ import annotations

from pathlib import Path

__all__ = ["DataError"]


class DataError(ValueError):
    """Input data that cannot be used: missing, corrupt, truncated or inconsistent.

    The message is one line that names the file (and line, when known) and the problem.
    """

    def __init__(self, path: str | Path | None, problem: str, line: int | None = None) -> None:
        where = "" if path is None else f"{path}" + (f":{line}" if line is not None else "") + ": "
        super().__init__(f"{where}{problem}")
        self.path = None if path is None else Path(path)
        self.problem = problem
        self.line = line
