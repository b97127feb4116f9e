"""``loopgraph view``: open a run's rerun recording in the viewer."""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

from loopgraph.frontend.errors import DataError


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add this command's parser."""
    view = subparsers.add_parser("view", help="open a run's rerun recording in the viewer")
    view.add_argument("path", type=Path, help="an output folder holding a .rrd, or the .rrd itself")
    view.set_defaults(handler=run)


def _find_recording(path: Path) -> Path:
    if path.is_file():
        return path
    if not path.is_dir():
        raise DataError(path, "no such file or folder")
    recordings = sorted(path.glob("*.rrd"))
    if not recordings:
        raise DataError(path, "holds no .rrd recording (run 'loopgraph process ... --save FILE.rrd')")
    return recordings[0]


def _viewer() -> str | None:
    """The ``rerun`` executable: beside this Python first (a venv used without activating it,
    as the README's ``.venv/bin/loopgraph view``), else on PATH."""
    beside = Path(sys.executable).parent / "rerun"
    if beside.is_file() and os.access(beside, os.X_OK):
        return str(beside)
    return shutil.which("rerun")


def run(args: argparse.Namespace) -> int:
    """Find the recording and start the viewer on it."""
    recording = _find_recording(args.path)
    viewer = _viewer()
    if viewer is None:
        raise DataError(None, "the rerun viewer is not on PATH (it comes with rerun-sdk)")
    headless = not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    if sys.platform.startswith("linux") and headless:
        raise DataError(
            recording,
            f"no display for a viewer window; open it in a browser: {viewer} --web-viewer {recording}",
        )
    print(f"opening {recording}")
    return subprocess.call([viewer, str(recording)])
