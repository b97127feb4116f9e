"""Atomic output: a file written to a temporary file beside it, a folder staged beside it; renamed.

A reader never sees a half-written output; on error the temporary file (or staged folder) is
removed and the target is left as it was. Output folders are checked before any work
(``check_output_folder``): a bad ``--out`` is a one-line error at once, not after minutes of work,
and a run folder is either complete or absent (``staged_folder``).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sys
import tempfile
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from loopgraph.frontend.errors import DataError

__all__ = [
    "atomic_write",
    "atomic_write_text",
    "atomic_write_bytes",
    "check_output_folder",
    "check_output_file",
    "staged_folder",
    "remove_tree",
]


def _umask() -> int:
    """The process's umask (read by setting it and putting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "w", **open_kwargs) -> Iterator[IO]:
    """Open a temporary file for writing that replaces ``path`` when the block ends cleanly.

    Parameters
    ----------
    path : path-like
        The final file. Its folder must exist.
    mode : str
        ``"w"`` (text, UTF-8 unless ``encoding`` is given) or ``"wb"``.
    """
    path = Path(path)
    if "b" not in mode:
        open_kwargs.setdefault("encoding", "utf-8")
        open_kwargs.setdefault("newline", "\n")
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        # mkstemp makes the file 0600; give it the mode a plain open() would (0666 minus umask)
        os.chmod(tmp, 0o666 & ~_umask())
        with os.fdopen(fd, mode, **open_kwargs) as handle:
            yield handle
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` atomically (UTF-8)."""
    with atomic_write(path, "w") as handle:
        handle.write(text)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_write(path, "wb") as handle:
        handle.write(data)


def check_output_folder(out: str | Path, overwrite: bool = False) -> Path:
    """``out`` as a Path if a run may be written there; ``DataError`` naming the problem if not."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise DataError(out, "exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise DataError(out, "output folder is not empty (--overwrite replaces it)")
    parent = out.resolve().parent
    for ancestor in (parent, *parent.parents):
        if ancestor.exists():
            if not ancestor.is_dir():
                raise DataError(out, f"cannot create the output folder: {ancestor} is a file")
            if not os.access(ancestor, os.W_OK | os.X_OK):
                raise DataError(out, f"cannot create the output folder: {ancestor} is not writable")
            break
    return out


def check_output_file(path: str | Path) -> Path:
    """``path`` as a Path if a file may be written there (its folder may not exist yet)."""
    path = Path(path)
    if path.is_dir():
        raise DataError(path, "is a folder, expected a file name")
    check_output_folder(path.parent if str(path.parent) else Path("."), overwrite=True)
    return path


@contextlib.contextmanager
def staged_folder(out: str | Path, overwrite: bool = False) -> Iterator[Path]:
    """A fresh hidden folder beside ``out`` to write into; renamed to ``out`` when the block ends.

    On an exception (or an interrupt) the staged folder is removed and ``out`` is left as it
    was. With ``overwrite`` an existing ``out`` is replaced as a whole.
    """
    out = check_output_folder(out, overwrite)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        stage = out.parent / f".{out.name}.{uuid.uuid4().hex[:12]}.part"
        stage.mkdir()
    except OSError as exc:
        raise DataError(out, f"cannot create the output folder: {exc.strerror or exc}") from None
    try:
        yield stage
        if out.exists():
            old = out.parent / f".{out.name}.{uuid.uuid4().hex[:12]}.old"
            os.replace(out, old)
            try:
                os.replace(stage, out)
            except BaseException:
                os.replace(old, out)
                raise
            remove_tree(old)
        else:
            os.replace(stage, out)
    except BaseException:
        remove_tree(stage)
        raise


def remove_tree(path: Path) -> None:
    """Delete a folder tree, read-only sub-folders included (they are made writable first)."""

    def make_writable_and_retry(function, name, _exc) -> None:
        parent = os.path.dirname(name)
        with contextlib.suppress(OSError):
            os.chmod(parent, os.stat(parent).st_mode | 0o700)
            os.chmod(name, os.stat(name).st_mode | 0o700)
            function(name)

    if not path.exists():
        return
    if sys.version_info >= (3, 12):  # onerror is deprecated there
        shutil.rmtree(path, onexc=make_writable_and_retry)
    else:
        shutil.rmtree(path, onerror=make_writable_and_retry)
