"""A run's output folder, written all at once: staged in a hidden sibling, renamed into place.

Checked before any processing (a bad ``--out`` is a one-line error at once, not after minutes of
work), then filled in a temporary sibling folder and renamed onto the target when the run
succeeds, so a run folder is either complete or absent: nothing stale survives an
``overwrite``, and an interrupted run leaves nothing behind.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import uuid
from collections.abc import Iterator
from pathlib import Path

from loopgraph.frontend.errors import DataError

__all__ = ["check_output_folder", "staged_folder", "check_output_file"]


def check_output_folder(out: str | Path, overwrite: bool = False) -> Path:
    """``out`` as a Path if a run may be written there; ``DataError`` naming the problem if not."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise DataError(out, "exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise DataError(out, "output folder is not empty (pass --overwrite to replace it)")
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
            os.replace(stage, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(stage, out)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
