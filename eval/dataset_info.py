"""What any dataset holds: front-end kinds via ``frontend.datasets.inspect``, plus pose graphs and
trajectory files, which only the back end and evaluation read.

Kinds added here (detected in this order, after the front-end kinds):

==============  ==========================================================================
kind            detected by
==============  ==========================================================================
``g2o``         a file named ``*.g2o``, or whose first data line starts with a g2o vertex or
                edge tag (``VERTEX_SE2``, ``EDGE_SE2``, ``VERTEX_SE3:QUAT``, ``EDGE_SE3:QUAT``)
``tum``         a text file whose first data line has 8 fields (``t tx ty tz qx qy qz qw``)
``kitti``       a text file whose first data line has 12 fields (3x4 row-major pose)
``euroc``       a ``*.csv`` file whose first data line has 8 or more comma-separated fields
                (EuRoC ground truth: ``timestamp [ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z, ...``)
==============  ==========================================================================

A g2o description has ``poses``, ``edges``, ``loop_edges`` (edges between non-consecutive
vertices), ``odometry_edges``, ``dimension`` (2 or 3) and ``path_length`` of the vertex
estimates [m]. Beside a Vertigo graph (``<stem>_nodes_groundTruth.dat`` / ``<stem>_edges_groundTruth.dat``
or ``groundtruth_poses.txt`` / ``groundtruth_edges.txt``) it adds ``ground_truth_poses``,
``ground_truth_edges`` and ``ground_truth_path_length`` [m]. A trajectory description has
``poses``, ``duration`` [s] (TUM and EuRoC; KITTI files have no clock), ``path_length`` [m] and,
for a TUM file whose stamps repeat, ``repeated_stamps`` (lines replaced by the later line with
the same stamp, ``read_tum(duplicates="last")``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from loopgraph.frontend.datasets.inspect import describe as describe_frontend
from loopgraph.frontend.datasets.inspect import detect_kind, path_length
from loopgraph.frontend.errors import DataError

__all__ = ["G2O_TAGS", "describe", "detect_any_kind", "read_vertigo_edges"]

G2O_TAGS = ("VERTEX_SE2", "EDGE_SE2", "VERTEX_SE3:QUAT", "EDGE_SE3:QUAT")
_TRAJECTORY_FIELDS = {8: "tum", 12: "kitti"}
_PROBE_BYTES = 65536


def _first_data_line(path: Path) -> list[str]:
    """Fields of the first non-blank, non-comment line in the first 64 KiB of ``path``."""
    try:
        with path.open("rb") as handle:
            head = handle.read(_PROBE_BYTES)
    except OSError as exc:
        raise DataError(path, f"cannot read: {exc}") from None
    for line in head.decode("latin-1").splitlines():
        fields = line.split()
        if fields and not fields[0].startswith("#"):
            return fields
    return []


def detect_any_kind(path: str | Path) -> str | None:
    """The kind of ``path``: a front-end kind, ``"g2o"``, ``"tum"``, ``"kitti"``, ``"euroc"`` or None.

    Raises
    ------
    DataError
        ``path`` does not exist.
    """
    kind = detect_kind(path)
    if kind is not None or Path(path).is_dir():
        return kind
    path = Path(path)
    if path.suffix.lower() == ".g2o":
        return "g2o"
    fields = _first_data_line(path)
    if fields and fields[0] in G2O_TAGS:
        return "g2o"
    if path.suffix.lower() == ".csv":
        return "euroc" if fields and len(" ".join(fields).split(",")) >= 8 else None
    return _TRAJECTORY_FIELDS.get(len(fields))


def describe(path: str | Path) -> dict[str, Any]:
    """Describe the dataset at ``path``, whatever its kind.

    Parameters
    ----------
    path : str or path
        ``"synthetic"``, a dataset or image folder, the Lip6 root, a CARMEN log, a loop matrix,
        a g2o graph or a TUM / KITTI / EuRoC trajectory.

    Returns
    -------
    dict
        JSON-serialisable: ``kind``, ``path``, ``frames`` and the keys that apply (see this
        module's and ``frontend.datasets.inspect``'s docstrings).

    Raises
    ------
    DataError
        Missing path, unknown kind, or the reader's error on bad data.
    """
    kind = detect_any_kind(path)
    if kind == "g2o":
        return _describe_g2o(Path(path))
    if kind == "tum":
        return _describe_tum(Path(path))
    if kind == "kitti":
        return _describe_kitti(Path(path))
    if kind == "euroc":
        return _describe_euroc(Path(path))
    if kind is None:
        raise DataError(path, "not a dataset of a known kind (folder, image folder, Lip6, CARMEN log, "
                              ".mat loop matrix, g2o graph, TUM, KITTI or EuRoC trajectory)")
    return describe_frontend(path)


def _vertigo_table(path: Path, columns: int) -> np.ndarray:
    """Rows of a whitespace table with ``columns`` finite numbers each, shape (rows, columns)."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(path, f"cannot read: {exc}") from None
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        fields = line.split()
        if not fields or fields[0].startswith("#"):
            continue
        if len(fields) != columns:
            raise DataError(path, f"expected {columns} fields, got {len(fields)} (truncated line?)", number)
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise DataError(path, f"not a number in {line.strip()!r}", number) from None
        if not all(map(math.isfinite, values)):
            raise DataError(path, "NaN or inf value", number)
        rows.append(values)
    if not rows:
        raise DataError(path, "no data lines")
    return np.array(rows, dtype=np.float64)


def read_vertigo_edges(path: str | Path) -> int:
    """Number of ground-truth edges listed in a Vertigo edge file (``i j`` then numbers per line).

    Raises
    ------
    DataError
        Naming file and line: fewer than 3 fields, bad number, NaN / inf, a line whose field count
        differs from the first.
    """
    path = Path(path)
    fields = _first_data_line(path)
    if len(fields) < 3:
        raise DataError(path, f"edge lines need i, j and a measurement, got {len(fields)} fields")
    return len(_vertigo_table(path, len(fields)))


def _vertigo_truth(path: Path) -> dict[str, Any]:
    """Counts of the Vertigo ground-truth files beside the graph ``path`` (empty when none)."""
    from loopgraph.backend.graph_datasets import read_xytheta

    candidates = (
        (path.with_name(f"{path.stem}_nodes_groundTruth.dat"),
         path.with_name(f"{path.stem}_edges_groundTruth.dat")),
        (path.with_name("groundtruth_poses.txt"), path.with_name("groundtruth_edges.txt")),
    )
    for nodes, edges in candidates:
        if nodes.is_file():
            poses = read_xytheta(nodes)
            out: dict[str, Any] = {
                "ground_truth_poses": len(poses),
                "ground_truth_path_length": path_length(poses[:, :2, 2]),
            }
            if edges.is_file():
                out["ground_truth_edges"] = read_vertigo_edges(edges)
            return out
    return {}


def _describe_g2o(path: Path) -> dict[str, Any]:
    from loopgraph.backend.g2o import read_g2o

    graph = read_g2o(path)
    kinds = [c.kind for c in graph.constraints]
    dimension = 2 if graph.poses.shape[1] == 3 else 3
    positions = graph.poses[:, :dimension, -1]
    return {
        "kind": "g2o",
        "path": str(path),
        "frames": len(graph),
        "dimension": dimension,
        "poses": len(graph),
        "edges": len(kinds),
        "odometry_edges": kinds.count("odometry"),
        "loop_edges": kinds.count("loop"),
        "path_length": path_length(positions),
        **_vertigo_truth(path),
    }


def _trajectory_info(
    kind: str, path: Path, stamps: np.ndarray | None, positions: np.ndarray
) -> dict[str, Any]:
    """Description of a trajectory: stamps (N,) [s] or None, positions (N, 3) [m]."""
    out: dict[str, Any] = {"kind": kind, "path": str(path), "frames": len(positions), "poses": len(positions)}
    if stamps is not None and len(stamps):
        out["duration"] = float(stamps[-1] - stamps[0])
    out["path_length"] = path_length(positions)
    return out


def _data_line_count(path: Path) -> int:
    """Non-blank lines not starting with ``#`` (the data lines of a TUM file)."""
    text = path.read_text(encoding="utf-8", errors="replace")
    return sum(1 for line in text.splitlines() if line.strip() and not line.strip().startswith("#"))


def _describe_tum(path: Path) -> dict[str, Any]:
    from loopgraph.eval.trajectory_io import read_tum

    trajectory = read_tum(path, duplicates="last")  # the later of two equal stamps wins, as evo
    out = _trajectory_info("tum", path, trajectory.stamps, trajectory.positions)
    repeated = _data_line_count(path) - len(trajectory)
    if repeated:
        out["repeated_stamps"] = repeated
    return out


def _describe_kitti(path: Path) -> dict[str, Any]:
    from loopgraph.eval.trajectory_io import read_kitti

    trajectory = read_kitti(path)
    return _trajectory_info("kitti", path, None, trajectory.positions)


def _describe_euroc(path: Path) -> dict[str, Any]:
    from loopgraph.eval.trajectory_io import read_euroc_csv

    trajectory = read_euroc_csv(path)
    return _trajectory_info("euroc", path, trajectory.stamps, trajectory.positions)
