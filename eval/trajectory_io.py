"""Trajectory files in the TUM RGB-D format, and SE(2) runs lifted to trajectories.

A TUM file holds one pose per line, ``timestamp tx ty tz qx qy qz qw`` (seconds, metres, unit
quaternion with the scalar last), separated by white space; lines starting with ``#`` are
comments. Numbers are written with Python's shortest round-trip ``repr``, so stamps and
translations survive write → read bit for bit; rotations go through a quaternion and come back
equal to about 1e-16.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from frontend.atomic import atomic_write
from frontend.errors import DataError
from frontend.geometry import quat_to_rotation, rotation_to_quat, se2_to_se3, se3
from frontend.types import Trajectory

__all__ = ["TUM_HEADER", "write_tum", "read_tum", "trajectory_from_se2"]

TUM_HEADER = "# timestamp tx ty tz qx qy qz qw"

_COLUMNS = 8
# Below this norm a quaternion carries no usable rotation (same bound as frontend.geometry).
_MIN_QUAT_NORM = 1e-10


def _format(value: float) -> str:
    # repr of a Python float is the shortest string that parses back to the same double.
    return repr(float(value))


def write_tum(path: str | Path, trajectory: Trajectory) -> None:
    """Write ``trajectory`` to ``path`` in the TUM format, atomically.

    Parameters
    ----------
    path : path-like
        Output file; its folder must exist. Replaced only once fully written.
    trajectory : Trajectory
        Stamps [s] and poses ``T_world_body`` (N, 4, 4); rotations must be orthonormal.
    """
    quats = rotation_to_quat(trajectory.poses[:, :3, :3]) if len(trajectory) else np.zeros((0, 4))
    positions = trajectory.positions
    with atomic_write(path, "w") as handle:
        handle.write(TUM_HEADER + "\n")
        for stamp, p, q in zip(trajectory.stamps, positions, quats, strict=True):
            handle.write(" ".join(_format(v) for v in (stamp, *p, *q)) + "\n")


def _parse_line(path: Path, number: int, text: str) -> np.ndarray:
    """The 8 finite numbers of one data line, shape (8,)."""
    fields = text.split()
    if len(fields) != _COLUMNS:
        problem = f"expected {_COLUMNS} columns (timestamp tx ty tz qx qy qz qw), got {len(fields)}"
        raise DataError(path, problem, number)
    try:
        values = np.array([float(f) for f in fields])
    except ValueError as exc:
        raise DataError(path, f"not a number: {exc}", number) from None
    if not np.all(np.isfinite(values)):
        raise DataError(path, "NaN or inf value", number)
    if np.linalg.norm(values[4:]) < _MIN_QUAT_NORM:
        raise DataError(path, "quaternion of zero norm", number)
    return values


def read_tum(path: str | Path) -> Trajectory:
    """Read a TUM trajectory file.

    Parameters
    ----------
    path : path-like
        The file. Comment lines (``#``) and blank lines are skipped; quaternions are normalised.

    Returns
    -------
    Trajectory
        Stamps (N,) [s] and poses (N, 4, 4).

    Raises
    ------
    DataError
        Naming the file (and line) when it is missing, empty, has a line with the wrong number of
        columns, a NaN / inf, a zero quaternion, or a stamp not later than the one before.
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        raise DataError(path, "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(path, f"cannot read: {exc}") from None
    rows: list[np.ndarray] = []
    previous = -math.inf
    for number, line in enumerate(lines, start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        values = _parse_line(path, number, text)
        if values[0] <= previous:
            raise DataError(path, f"timestamp {values[0]!r} is not after the previous {previous!r}", number)
        previous = values[0]
        rows.append(values)
    if not rows:
        raise DataError(path, "no poses in file")
    data = np.stack(rows)
    poses = se3(quat_to_rotation(data[:, 4:]), data[:, 1:4])
    return Trajectory(data[:, 0], poses)


def trajectory_from_se2(stamps: np.ndarray, poses: np.ndarray) -> Trajectory:
    """Lift a planar run into a trajectory on the z = 0 plane.

    Parameters
    ----------
    stamps : ndarray, shape (N,)
        Strictly increasing times [s].
    poses : ndarray, shape (N, 3, 3)
        SE(2) poses ``T_world_body``.

    Returns
    -------
    Trajectory
        Poses (N, 4, 4) rotating about z only.
    """
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (3, 3):
        raise ValueError(f"SE(2) poses must be (N, 3, 3), got {poses.shape}")
    return Trajectory(np.asarray(stamps, dtype=np.float64), se2_to_se3(poses))
