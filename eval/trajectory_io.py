"""Trajectory files (TUM, KITTI, EuRoC ground truth), and SE(2) runs lifted to trajectories.

A TUM file holds one pose per line, ``timestamp tx ty tz qx qy qz qw`` (seconds, metres, unit
quaternion with the scalar last), separated by white space; lines starting with ``#`` are
comments. Numbers are written with Python's shortest round-trip ``repr``, so stamps and
translations survive write → read bit for bit; rotations go through a quaternion and come back
equal to about 1e-16.

A KITTI pose file holds the first three rows of ``T_world_body`` per line, row-major (12
numbers); it has no stamps: they come from an optional times file (one stamp [s] per line, as
KITTI's ``times.txt``) or are the frame indices 0, 1, 2 ... The matrices are kept as written
(KITTI's rotations are orthonormal to about 1e-7 only), so write → read is exact.

A EuRoC ground-truth CSV (``state_groundtruth_estimate0/data.csv``) holds ``timestamp [ns],
p_x, p_y, p_z, q_w, q_x, q_y, q_z`` and further columns (velocity, biases) that are ignored.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from loopgraph.frontend.atomic import atomic_write
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.geometry import quat_to_rotation, rotation_to_quat, se2_to_se3, se3
from loopgraph.frontend.textfile import read_lines
from loopgraph.frontend.types import Trajectory

__all__ = [
    "TUM_HEADER",
    "TRAJECTORY_FORMATS",
    "write_tum",
    "read_tum",
    "write_kitti",
    "read_kitti",
    "read_euroc_csv",
    "read_trajectory",
    "trajectory_from_se2",
]

TRAJECTORY_FORMATS = ("tum", "kitti", "euroc")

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


def read_tum(path: str | Path, *, duplicates: str = "error") -> Trajectory:
    """Read a TUM trajectory file.

    Parameters
    ----------
    path : path-like
        The file. Comment lines (``#``) and blank lines are skipped; quaternions are normalised.
    duplicates : str
        What a stamp equal to the previous one does: ``"error"`` (default) or ``"last"`` (the
        later line replaces the earlier; the TUM fr2/desk ground truth has one such pair, and
        evo's nearest-stamp association never picks the earlier of two equal stamps either).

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
    if duplicates not in ("error", "last"):
        raise ValueError(f"duplicates must be 'error' or 'last', got {duplicates!r}")
    path = Path(path)
    rows: list[np.ndarray] = []
    previous = -math.inf
    for number, text in _data_lines(path):
        values = _parse_line(path, number, text)
        if values[0] == previous and duplicates == "last":
            rows[-1] = values
            continue
        if values[0] <= previous:
            problem = f"timestamp {float(values[0])!r} is not after the previous {previous!r}"
            raise DataError(path, problem, number)
        previous = float(values[0])
        rows.append(values)
    if not rows:
        raise DataError(path, "no poses in file")
    data = np.stack(rows)
    poses = se3(quat_to_rotation(data[:, 4:]), data[:, 1:4])
    return Trajectory(data[:, 0], poses)


def _data_lines(path: Path, comment: str = "#") -> list[tuple[int, str]]:
    """``(line number, stripped text)`` of the non-blank, non-comment lines of a text file."""
    lines = read_lines(path)
    found = []
    for number, line in enumerate(lines, start=1):
        text = line.strip()
        if text and not text.startswith(comment):
            found.append((number, text))
    return found


def _numbers(path: Path, number: int, fields: list[str], expected: str) -> np.ndarray:
    """The finite floats of one line's fields; DataError naming file:line otherwise."""
    try:
        values = np.array([float(f) for f in fields])
    except ValueError as exc:
        raise DataError(path, f"not a number ({expected}): {exc}", number) from None
    if not np.all(np.isfinite(values)):
        raise DataError(path, "NaN or inf value", number)
    return values


def _read_times(path: Path, n: int) -> np.ndarray:
    """A KITTI times file: one strictly increasing stamp [s] per line, exactly ``n`` of them."""
    stamps, previous = [], -math.inf
    for number, text in _data_lines(path):
        fields = text.split()
        if len(fields) != 1:
            raise DataError(path, f"expected 1 column (time stamp), got {len(fields)}", number)
        stamp = float(_numbers(path, number, fields, "time stamp")[0])
        if stamp <= previous:
            raise DataError(path, f"time stamp {stamp!r} is not after the previous {previous!r}", number)
        previous = stamp
        stamps.append(stamp)
    if len(stamps) != n:
        raise DataError(path, f"has {len(stamps)} time stamps for {n} poses")
    return np.array(stamps)


def write_kitti(path: str | Path, trajectory: Trajectory, times_path: str | Path | None = None) -> None:
    """Write ``trajectory`` as a KITTI pose file (and its stamps as a times file), atomically.

    Parameters
    ----------
    path : path-like
        Pose file: 12 numbers per line, the first three rows of each pose, row-major.
    trajectory : Trajectory
        Poses (N, 4, 4); the bottom row is not stored.
    times_path : path-like or None
        Also write the stamps [s], one per line.
    """
    with atomic_write(path, "w") as handle:
        for pose in trajectory.poses:
            handle.write(" ".join(_format(v) for v in pose[:3].ravel()) + "\n")
    if times_path is not None:
        with atomic_write(times_path, "w") as handle:
            handle.writelines(_format(t) + "\n" for t in trajectory.stamps)


def read_kitti(path: str | Path, times_path: str | Path | None = None) -> Trajectory:
    """Read a KITTI pose file.

    Parameters
    ----------
    path : path-like
        12 numbers per line (``#`` comments and blank lines skipped).
    times_path : path-like or None
        Times file with one stamp [s] per pose; without it the stamps are 0, 1, 2 ... (frames).

    Returns
    -------
    Trajectory
        Poses (N, 4, 4) exactly as written (not re-orthonormalised).

    Raises
    ------
    DataError
        Naming file and line: missing file, wrong column count, bad number, NaN / inf; a times
        file of another length or with a stamp not after the previous one; an empty file.
    """
    path = Path(path)
    rows = []
    for number, text in _data_lines(path):
        fields = text.split()
        if len(fields) != 12:
            raise DataError(path, f"expected 12 columns (3x4 pose, row-major), got {len(fields)}", number)
        rows.append(_numbers(path, number, fields, "pose entry"))
    if not rows:
        raise DataError(path, "no poses in file")
    poses = np.tile(np.eye(4), (len(rows), 1, 1))
    poses[:, :3, :] = np.stack(rows).reshape(-1, 3, 4)
    if times_path is None:
        stamps = np.arange(len(rows), dtype=np.float64)
    else:
        stamps = _read_times(Path(times_path), len(rows))
    return Trajectory(stamps, poses)


def read_euroc_csv(path: str | Path) -> Trajectory:
    """Read a EuRoC MAV ground-truth CSV (``timestamp [ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z, ...``).

    Returns
    -------
    Trajectory
        Stamps [s] (nanoseconds / 1e9, as evo) and poses (N, 4, 4); quaternions normalised.

    Raises
    ------
    DataError
        Naming file and line: fewer than 8 columns, a bad number, a zero quaternion, a stamp not
        after the previous one, or no data line.
    """
    path = Path(path)
    rows, previous = [], -math.inf
    for number, text in _data_lines(path):
        fields = [f.strip() for f in text.split(",")]
        if len(fields) < 8:
            raise DataError(path, f"expected at least 8 comma-separated columns, got {len(fields)}", number)
        values = _numbers(path, number, fields[:8], "EuRoC column")
        if np.linalg.norm(values[4:8]) < _MIN_QUAT_NORM:
            raise DataError(path, "quaternion of zero norm", number)
        stamp = values[0] / 1e9
        if stamp <= previous:
            raise DataError(path, f"timestamp {fields[0]} is not after the previous one", number)
        previous = stamp
        rows.append(values)
    if not rows:
        raise DataError(path, "no poses in file")
    data = np.stack(rows)
    quats = np.roll(data[:, 4:8], -1, axis=1)  # w x y z -> x y z w
    return Trajectory(data[:, 0] / 1e9, se3(quat_to_rotation(quats), data[:, 1:4]))


def read_trajectory(path: str | Path, fmt: str = "tum", times_path: str | Path | None = None) -> Trajectory:
    """Read a trajectory in one of ``TRAJECTORY_FORMATS`` (TUM with ``duplicates="last"``)."""
    if fmt == "tum":
        return read_tum(path, duplicates="last")
    if fmt == "kitti":
        return read_kitti(path, times_path)
    if fmt == "euroc":
        return read_euroc_csv(path)
    raise ValueError(f"trajectory format must be one of {TRAJECTORY_FORMATS}, got {fmt!r}")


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
