"""Pose-graph file formats besides g2o, and the benchmark pose graphs with their ground truth.

``read_pose_graph`` reads any of them (g2o included), telling the format by the file's tags.

Vertigo graphs (under ``<data root>/posegraphs``) are g2o files; their ground truth is
``*_nodes_groundTruth.dat`` (``x y theta`` per line, line k = vertex k; Manhattan) or
``groundtruth_poses.txt`` (``id x y theta``; ring, ringCity). Intel has none. An edge-only graph
(``EDGE_ONLY_GRAPHS``) is a Vertigo graph read as if its file had no vertex lines: the initial
guess composed along the edges (``pose_graph.spanning_tree_poses``), as ``read_g2o`` builds it
for such a file; its truth is the Vertigo graph's. The gtsam wheel's
graphs (found by the caller, e.g. with ``gtsam.findExampleDataFile``, and passed as paths):

- ``sphere2500.txt``: ``EDGE3 i j x y z roll pitch yaw`` + 21 upper-triangle information
  values. Measured against ``gtsam.readG2o`` (gtsam 4.3): the rotation is
  ``Rz(yaw) Ry(pitch) Rx(roll)`` and the information is already in gtsam's ``(rot, trans)``
  order (no block swap). No vertices: the initial guess is the odometry chain. The ground truth
  ``sphere2500_groundtruth.txt`` has the same edges, noise-free; its odometry chain is the truth.
- ``T1_city10000_04.txt``: ``EDGE2 i 1 j 0 m x y theta ...`` with ``m`` candidate measurements,
  the first the right one (as gtsam's ISAM2_City10000 example reads it); every edge has gtsam's
  example noise, sigmas ``(1/30, 1/30, 1/100)``. Truth: ``ISAM2_GT_city10000.txt``, ``x y theta``
  per line.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from loopgraph.backend.g2o import information_from_upper, read_g2o
from loopgraph.backend.pcm import odometry_chain
from loopgraph.backend.pose_graph import Constraint, PoseGraph, spanning_tree_poses
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.geometry import se2, se3
from loopgraph.frontend.textfile import parse_index, parse_numbers, read_lines

__all__ = [
    "VERTIGO_GRAPHS",
    "EDGE_ONLY_GRAPHS",
    "WHEEL_GRAPHS",
    "BENCHMARK_GRAPHS",
    "CITY_SIGMAS",
    "BenchmarkGraph",
    "read_xytheta",
    "read_toro",
    "read_edge3",
    "read_city10000",
    "POSE_GRAPH_FORMATS",
    "pose_graph_format",
    "read_pose_graph",
    "load_vertigo",
    "load_wheel",
    "load_benchmark_graph",
]

VERTIGO_GRAPHS = {
    "manhattan": ("manhattan/manhattanOlson3500.g2o", "manhattan/manhattanOlson3500_nodes_groundTruth.dat"),
    "ring": ("ring/ring.g2o", "ring/groundtruth_poses.txt"),
    "ringCity": ("ringCity/ringCity.g2o", "ringCity/groundtruth_poses.txt"),
    "intel": ("intel/intel.g2o", None),
}
EDGE_ONLY_GRAPHS = {"manhattan-edges": "manhattan"}
"""Name -> the Vertigo graph read without its vertices (initial guess composed along the edges)."""
WHEEL_GRAPHS = {
    "sphere2500": ("sphere2500.txt", "sphere2500_groundtruth.txt"),
    "city10000": ("T1_city10000_04.txt", "ISAM2_GT_city10000.txt"),
}
BENCHMARK_GRAPHS = (*VERTIGO_GRAPHS, *WHEEL_GRAPHS, *EDGE_ONLY_GRAPHS)
"""Every graph ``load_benchmark_graph`` knows by name."""
CITY_SIGMAS = np.array([1.0 / 30.0, 1.0 / 30.0, 1.0 / 100.0])
"""Per-edge standard deviations of city10000 [m, m, rad] (gtsam's example)."""


@dataclass(frozen=True)
class BenchmarkGraph:
    """A pose graph and, when known, its true poses ``(N, 3, 3)`` / ``(N, 4, 4)``."""

    name: str
    graph: PoseGraph
    truth: np.ndarray | None


def _table(path: Path, columns: tuple[int, ...]) -> np.ndarray:
    lines = [line for line in read_lines(path) if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise DataError(path, "no data rows")
    try:
        data = np.loadtxt(lines, ndmin=2)
    except ValueError as exc:
        raise DataError(path, f"cannot read numeric table: {exc}") from None
    if data.shape[1] not in columns or not np.all(np.isfinite(data)):
        raise DataError(
            path, f"expected {' or '.join(map(str, columns))} finite columns, got {data.shape[1]}"
        )
    return data


def read_xytheta(path: str | Path) -> np.ndarray:
    """SE(2) poses ``(N, 3, 3)`` from ``x y theta`` lines, or ``id x y theta`` lines sorted by id."""
    path = Path(path)
    data = _table(path, (3, 4))
    if data.shape[1] == 4:
        raw = data[:, 0]
        if not np.all((raw == np.round(raw)) & (np.abs(raw) < 2**31)):
            raise DataError(path, "pose ids must be integers")
        ids = raw.astype(int)
        if not np.array_equal(np.sort(ids), np.arange(len(ids))):
            raise DataError(path, "pose ids are not 0 .. N-1")
        data = data[np.argsort(ids), 1:]
    return se2(data[:, 0], data[:, 1], data[:, 2])


def _ypr(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (
        np.cos(roll),
        np.sin(roll),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(yaw),
        np.sin(yaw),
    )
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return Rz @ Ry @ Rx


def _chained(n: int, constraints: list[Constraint], origin: np.ndarray) -> PoseGraph:
    """Graph initialised at its odometry chain from ``origin``."""
    seed = PoseGraph(np.repeat(origin[None], n, axis=0), tuple(constraints))
    poses, _ = odometry_chain(seed)
    return PoseGraph(poses, seed.constraints)


def read_toro(path: str | Path) -> PoseGraph:
    """2-D graph in TORO's ``VERTEX2`` / ``EDGE2`` format (gtsam's ``w100.graph``, ``w10000.graph``).

    ``EDGE2 i j dx dy dtheta I11 I12 I22 I33 I13 I23`` measures node j in the frame of node i,
    with the information matrix in TORO's element order (not g2o's). Vertices give the initial
    estimate; edges between consecutive ids are odometry.
    """
    path = Path(path)
    vertices: dict[int, np.ndarray] = {}
    constraints = []
    for number, line in enumerate(read_lines(path), start=1):
        parts = line.split()
        if not parts or parts[0].startswith("#") or parts[0] == "EQUIV":
            continue  # EQUIV (TORO's node merging) is ignored, as gtsam.load2D ignores it
        if parts[0] == "VERTEX2" and len(parts) == 5:
            vertices[parse_index(parts[1], path, number)] = parse_numbers(parts[2:], path, number)
        elif parts[0] == "EDGE2" and len(parts) == 12:
            i, j = parse_index(parts[1], path, number), parse_index(parts[2], path, number)
            v = parse_numbers(parts[3:], path, number)
            i11, i12, i22, i33, i13, i23 = v[3:]
            info = np.array([[i11, i12, i13], [i12, i22, i23], [i13, i23, i33]])
            if np.any(np.linalg.eigvalsh(info) <= 0):
                raise DataError(path, "information matrix is not positive definite", number)
            kind = "odometry" if abs(i - j) == 1 else "loop"
            constraints.append(Constraint(i, j, se2(*v[:3]), info, kind, "toro", 1.0))
        else:
            expected = "expected VERTEX2 (5 fields) or EDGE2 (12 fields)"
            raise DataError(path, f"{expected}, got {parts[0]!r} with {len(parts)}", number)
    if not vertices:
        raise DataError(path, "no VERTEX2 line")
    if sorted(vertices) != list(range(len(vertices))):
        raise DataError(path, "vertex ids are not 0 .. N-1")
    if any(max(c.i, c.j) >= len(vertices) for c in constraints):
        raise DataError(path, "an edge refers to a vertex that is not in the file")
    poses = se2(*np.array([vertices[k] for k in range(len(vertices))]).T)
    return PoseGraph(poses, tuple(constraints))


def read_edge3(path: str | Path) -> PoseGraph:
    """3-D graph from ``EDGE3`` lines (sphere2500), initialised at its odometry chain."""
    path = Path(path)
    constraints = []
    for number, line in enumerate(read_lines(path), start=1):
        parts = line.split()
        if not parts:
            continue
        if parts[0] != "EDGE3" or len(parts) != 30:
            raise DataError(path, "expected EDGE3 with 29 fields", number)
        i, j = parse_index(parts[1], path, number), parse_index(parts[2], path, number)
        v = parse_numbers(parts[3:], path, number)
        info = information_from_upper(v[6:], 6)  # already (rot, trans): no block swap
        kind = "odometry" if abs(i - j) == 1 else "loop"
        constraints.append(Constraint(i, j, se3(_ypr(*v[3:6]), v[:3]), info, kind, "edge3", 1.0))
    if not constraints:
        raise DataError(path, "no EDGE3 lines")
    n = 1 + max(max(c.i, c.j) for c in constraints)
    return _chained(n, constraints, np.eye(4))


def read_city10000(path: str | Path) -> PoseGraph:
    """2-D graph from gtsam's City10000 lines (first measurement of each), at its odometry chain."""
    path = Path(path)
    info = np.diag(CITY_SIGMAS**-2.0)
    constraints = []
    for number, line in enumerate(read_lines(path), start=1):
        parts = line.split()
        if not parts:
            continue
        if parts[0] != "EDGE2" or len(parts) < 9:
            raise DataError(path, "expected 'EDGE2 i 1 j 0 m x y theta ...'", number)
        i, j = parse_index(parts[1], path, number), parse_index(parts[3], path, number)
        x, y, theta = parse_numbers(parts[6:9], path, number)
        kind = "odometry" if abs(i - j) == 1 else "loop"
        constraints.append(Constraint(i, j, se2(x, y, theta), info, kind, "city10000", 1.0))
    if not constraints:
        raise DataError(path, "no EDGE2 lines")
    n = 1 + max(max(c.i, c.j) for c in constraints)
    return _chained(n, constraints, np.eye(3))


POSE_GRAPH_FORMATS = ("g2o", "toro", "edge3", "city10000")
"""The pose-graph file formats ``read_pose_graph`` reads (see ``pose_graph_format``)."""


def pose_graph_format(path: str | Path) -> str:
    """The format of a pose-graph file, told by its tags (one of ``POSE_GRAPH_FORMATS``).

    ``VERTEX_*`` / ``EDGE_*`` tags: g2o; ``VERTEX2`` / ``EDGE2`` with vertices: TORO 2-D; ``EDGE3``
    lines alone: sphere2500's format; ``EDGE2`` lines without any ``VERTEX2``: gtsam's City10000.

    Raises
    ------
    DataError
        The file is unreadable, has no data line, or starts with a tag none of them uses.
    """
    path = Path(path)
    tags = {line.split(maxsplit=1)[0] for line in read_lines(path) if line.strip()}
    tags = {t for t in tags if not t.startswith("#")}
    if not tags:
        raise DataError(path, "no pose-graph lines")
    if any(t.startswith(("VERTEX_", "EDGE_")) for t in tags):
        return "g2o"
    if "VERTEX2" in tags:
        return "toro"
    if tags == {"EDGE2"}:
        return "city10000"
    if tags == {"EDGE3"}:
        return "edge3"
    known = "g2o (VERTEX_SE2/EDGE_SE2, VERTEX_SE3:QUAT/EDGE_SE3:QUAT), TORO 2-D, EDGE3, City10000"
    raise DataError(path, f"tags {' '.join(sorted(tags))} are none of the formats read: {known}")


def read_pose_graph(path: str | Path, file_format: str | None = None) -> PoseGraph:
    """Read a pose graph in one of ``POSE_GRAPH_FORMATS`` (default: ``pose_graph_format(path)``)."""
    readers = {"g2o": read_g2o, "toro": read_toro, "edge3": read_edge3, "city10000": read_city10000}
    if file_format is None:
        file_format = pose_graph_format(path)
    if file_format not in readers:
        raise ValueError(f"unknown pose-graph format {file_format!r}; choose one of {', '.join(readers)}")
    return readers[file_format](path)


def load_vertigo(name: str, root: str | Path) -> BenchmarkGraph:
    """One of ``VERTIGO_GRAPHS`` or ``EDGE_ONLY_GRAPHS`` from the folder holding the Vertigo graphs."""
    if name in EDGE_ONLY_GRAPHS:
        base = load_vertigo(EDGE_ONLY_GRAPHS[name], root)
        poses = spanning_tree_poses(
            len(base.graph), base.graph.constraints, np.eye(base.graph.poses.shape[1])
        )
        return BenchmarkGraph(name, base.graph.with_poses(poses), base.truth)
    graph_file, truth_file = VERTIGO_GRAPHS[name]
    graph = read_g2o(Path(root) / graph_file)
    truth = None if truth_file is None else read_xytheta(Path(root) / truth_file)
    if truth is not None and len(truth) != len(graph):
        raise DataError(Path(root) / truth_file, f"{len(truth)} true poses for {len(graph)} vertices")
    return BenchmarkGraph(name, graph, truth)


def load_wheel(
    name: str, graph_path: str | Path | None = None, truth_path: str | Path | None = None
) -> BenchmarkGraph:
    """One of ``WHEEL_GRAPHS`` from its two files (default: the installed gtsam wheel's)."""
    if graph_path is None or truth_path is None:
        from loopgraph.backend.gtsam_adapter import example_data_file

        graph_path, truth_path = (example_data_file(f) for f in WHEEL_GRAPHS[name])
    if name == "sphere2500":
        graph = read_edge3(graph_path)
        truth = read_edge3(truth_path).poses
    else:
        graph = read_city10000(graph_path)
        truth = read_xytheta(truth_path)
    if len(truth) != len(graph):
        raise DataError(Path(truth_path), f"{len(truth)} true poses for {len(graph)} nodes")
    return BenchmarkGraph(name, graph, truth)


def load_benchmark_graph(name: str, posegraphs: str | Path) -> BenchmarkGraph:
    """One of ``BENCHMARK_GRAPHS``: Vertigo and edge-only graphs from ``posegraphs``, the gtsam wheel's."""
    if name in WHEEL_GRAPHS:
        return load_wheel(name)
    if name not in VERTIGO_GRAPHS and name not in EDGE_ONLY_GRAPHS:
        raise ValueError(f"unknown benchmark graph {name!r}; choose one of {', '.join(BENCHMARK_GRAPHS)}")
    return load_vertigo(name, posegraphs)
