"""Reading a text file for a parser: lines and fields, or a one-line ``DataError`` naming the file."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from loopgraph.frontend.errors import DataError

__all__ = ["read_lines", "parse_numbers", "parse_index"]


def read_lines(path: str | Path) -> list[str]:
    """The lines of a UTF-8 text file, without line ends.

    Raises
    ------
    DataError
        The file is missing, unreadable, a folder, or not UTF-8 text.
    """
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise DataError(path, "file not found") from None
    except IsADirectoryError:
        raise DataError(path, "is a folder, not a file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(path, f"cannot read: {exc}") from None


def parse_numbers(tokens: list[str], path: str | Path, line: int) -> np.ndarray:
    """Finite floats, shape (len(tokens),), or ``DataError`` naming the file and line."""
    try:
        values = np.array([float(t) for t in tokens])
    except ValueError:
        raise DataError(path, f"not a number in {' '.join(tokens)!r}", line) from None
    if not np.all(np.isfinite(values)):
        raise DataError(path, "NaN or infinite value", line)
    return values


def parse_index(token: str, path: str | Path, line: int) -> int:
    """A non-negative integer id, or ``DataError`` naming the file and line."""
    try:
        value = int(token)
    except ValueError:
        raise DataError(path, f"id {token!r} is not an integer", line) from None
    if value < 0:
        raise DataError(path, f"negative id {value}", line)
    return value
