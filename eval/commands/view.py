"""``loopgraph view``: open a run's rerun recording in the viewer."""

from __future__ import annotations

import argparse
import shutil
import subprocess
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


def run(args: argparse.Namespace) -> int:
    """Find the recording and start the viewer on it."""
    recording = _find_recording(args.path)
    viewer = shutil.which("rerun")
    if viewer is None:
        raise DataError(None, "the rerun viewer is not on PATH (it comes with rerun-sdk)")
    print(f"opening {recording}")
    return subprocess.call([viewer, str(recording)])
