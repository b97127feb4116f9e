"""Reading a text file for a parser: lines, or a one-line ``DataError`` naming the file."""

from __future__ import annotations

from pathlib import Path

from frontend.errors import DataError

__all__ = ["read_lines"]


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
