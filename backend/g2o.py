"""Pose graphs in the g2o text format: ``VERTEX_SE2`` / ``EDGE_SE2`` and ``VERTEX_SE3:QUAT`` /
``EDGE_SE3:QUAT``.

Lines::

    VERTEX_SE2 id x y theta
    EDGE_SE2 i j dx dy dtheta  I11 I12 I13 I22 I23 I33
    VERTEX_SE3:QUAT id x y z qx qy qz qw
    EDGE_SE3:QUAT i j x y z qx qy qz qw  (21 upper-triangle entries, row by row)

Information convention
----------------------
SE(2): g2o's order ``(x, y, theta)`` is ours; the matrix is written as is.

SE(3): g2o orders the information ``(x, y, z, qx, qy, qz)``, translation first, ours is
``(rx, ry, rz, x, y, z)``: the two 3x3 blocks are swapped on write and read. Strictly, g2o's
rotational error is the imaginary part of the error quaternion, about *half* the rotation
vector, so a g2o rotation block would be 4 times ours (and the cross blocks 2 times).
gtsam 4.3 does not apply that factor: measured, ``gtsam.writeG2o`` writes the swapped blocks
unscaled and ``gtsam.readG2o`` reads them back unscaled. We match gtsam, so files move between
this module and gtsam (and the datasets shipped with it) without a change of weight; a file meant
for g2o itself would need its rotation block multiplied by 4.

What is written
---------------
Vertices ``0 .. N-1`` at the given poses (default ``graph.poses``), then one edge per odometry
and loop constraint in graph order. Prior constraints are skipped: g2o has no unary pose edge
in this vocabulary (``FIX`` pins a vertex exactly, which is not the same). A constraint's kind,
source and belief are not stored. Numbers use ``'%.17g'``, which reads back to the same double.

A file without vertex lines (edges only, as some public collections ship their graphs) gets an
initial guess composed along the edges (``pose_graph.spanning_tree_poses``: the odometry chain,
then loops for nodes it does not reach), from the smallest vertex id at the origin; one line on
stderr says so.

Reading back, vertex ids are mapped to ``0 .. N-1`` in sorted order; an edge between consecutive
indices (``|i - j| == 1``) is ``"odometry"``, any other ``"loop"``; source ``"g2o"``, belief 1.
Translations and information matrices round-trip bit for bit; rotations pass through an angle or
a quaternion and come back within one or two units in the last place.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from loopgraph.backend.pose_graph import Constraint, PoseGraph, spanning_tree_poses
from loopgraph.frontend.atomic import atomic_write
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.geometry import quat_to_rotation, rotation_to_quat, se2, se2_params, se3
from loopgraph.frontend.textfile import parse_index, parse_numbers, read_lines

__all__ = [
    "write_g2o",
    "read_g2o",
    "SKIPPED_TAGS",
    "information_from_upper",
    "information_to_upper",
    "measurement_fields",
    "measurement_text",
]

SKIPPED_TAGS = ("FIX",)
"""Tags read and ignored besides every ``PARAMS_*`` tag."""

# (fields after the tag, ids included; dimension) per tag
_VERTEX = {"VERTEX_SE2": (4, 2), "VERTEX_SE3:QUAT": (8, 3)}
_EDGE = {"EDGE_SE2": (11, 2), "EDGE_SE3:QUAT": (30, 3)}
_SWAP = np.array([3, 4, 5, 0, 1, 2])  # (trans, rot) <-> (rot, trans); its own inverse
_FMT = "%.17g"


def information_from_upper(values: np.ndarray, size: int, *, translation_first: bool = False) -> np.ndarray:
    """Symmetric information matrix from its upper triangle, row by row.

    The one reader of upper-triangle information for every pose-graph text format (g2o, EDGE3,
    the ``loopgraph optimize`` candidate CSV).

    Parameters
    ----------
    values : ndarray, shape (size * (size + 1) // 2,)
        The upper triangle, row by row.
    size : int
        Matrix size: 3 (SE(2)) or 6 (SE(3)).
    translation_first : bool
        The values are in g2o's SE(3) order ``(x, y, z, qx, qy, qz)``; the two 3x3 blocks are
        swapped into ours, ``(rx, ry, rz, x, y, z)``. Only with ``size`` 6.

    Returns
    -------
    ndarray, shape (size, size)
    """
    info = np.zeros((size, size))
    info[np.triu_indices(size)] = values
    info = info + np.triu(info, 1).T
    return _swapped(info) if translation_first else info


def information_to_upper(info: np.ndarray, *, translation_first: bool = False) -> np.ndarray:
    """Upper triangle, row by row, of an information matrix: the inverse of ``information_from_upper``."""
    if translation_first:
        info = _swapped(info)
    return info[np.triu_indices(len(info))]


def _swapped(info: np.ndarray) -> np.ndarray:
    if info.shape != (6, 6):
        raise ValueError(f"the (trans, rot) block swap needs a 6x6 matrix, got {info.shape}")
    return info[np.ix_(_SWAP, _SWAP)]


def _numbers(values: Sequence[float]) -> str:
    return " ".join(_FMT % float(v) for v in values)


def _pose_fields(T: np.ndarray) -> np.ndarray:
    """(x, y, theta) of an SE(2) matrix or (x, y, z, qx, qy, qz, qw) of an SE(3) matrix."""
    if T.shape == (3, 3):
        return se2_params(T)
    return np.concatenate([T[:3, 3], rotation_to_quat(T[:3, :3])])


def measurement_fields(c: Constraint) -> np.ndarray:
    """The numbers of a g2o edge line after its vertex ids: relative pose, then the information's
    upper triangle in g2o's order; shape (9,) in 2D, (28,) in 3D."""
    info = information_to_upper(c.information, translation_first=c.dim == 6)
    return np.concatenate([_pose_fields(c.T_i_j), info])


def measurement_text(c: Constraint) -> str:
    """``measurement_fields`` as g2o writes them (space-separated)."""
    return _numbers(measurement_fields(c))


def _edge_line(c: Constraint) -> str:
    tag = "EDGE_SE2" if c.dim == 3 else "EDGE_SE3:QUAT"
    return f"{tag} {c.i} {c.j} {measurement_text(c)}"


def write_g2o(graph: PoseGraph, path: str | Path, poses: np.ndarray | None = None) -> None:
    """Write a pose graph as a g2o file, atomically.

    Parameters
    ----------
    graph : PoseGraph
        Its odometry and loop constraints become edges; priors are skipped.
    path : path-like
        Output file; its folder must exist.
    poses : ndarray, shape (N, 3, 3) or (N, 4, 4), optional
        Vertex poses ``T_world_node`` (e.g. an optimised solution); default ``graph.poses``.
    """
    poses = graph.poses if poses is None else np.asarray(poses, dtype=np.float64)
    if poses.shape != graph.poses.shape:
        raise ValueError(f"poses must have the graph's shape {graph.poses.shape}, got {poses.shape}")
    tag = "VERTEX_SE2" if graph.dim == 3 else "VERTEX_SE3:QUAT"
    with atomic_write(path, "w") as out:
        for k, T in enumerate(poses):
            out.write(f"{tag} {k} {_numbers(_pose_fields(T))}\n")
        for c in graph.constraints:
            if c.kind != "prior":
                out.write(_edge_line(c) + "\n")


def _pose(values: np.ndarray, dim: int, path: Path, line: int) -> np.ndarray:
    """SE(2) from (x, y, theta) or SE(3) from (x, y, z, qx, qy, qz, qw)."""
    if dim == 2:
        return se2(*values)
    if np.linalg.norm(values[3:]) < 1e-12:
        raise DataError(path, "quaternion of zero norm", line)
    return se3(quat_to_rotation(values[3:]), values[:3])


def read_g2o(path: str | Path) -> PoseGraph:
    """Read a 2D or 3D g2o pose graph.

    Parameters
    ----------
    path : path-like
        A g2o file holding only ``VERTEX_SE2``/``EDGE_SE2`` or only
        ``VERTEX_SE3:QUAT``/``EDGE_SE3:QUAT`` lines (plus comments, ``FIX`` and ``PARAMS_*``).

    Returns
    -------
    PoseGraph
        Poses ``(N, 3, 3)`` or ``(N, 4, 4)`` in sorted vertex-id order; constraints in file order.

    Raises
    ------
    DataError
        Naming file and line: unknown tag, wrong field count, bad number, NaN, 2D and 3D mixed,
        duplicate vertex, edge to an unknown vertex, self-edge; no vertices nor edges; edges
        only that leave some vertex unconnected.
    """
    path = Path(path)
    dim: int | None = None
    vertices: dict[int, np.ndarray] = {}
    edges: list[tuple[int, int, int, np.ndarray, np.ndarray]] = []  # line, id_i, id_j, T, info
    for number, text in enumerate(read_lines(path), start=1):
        tokens = text.split()
        if not tokens or tokens[0].startswith("#"):
            continue
        tag, rest = tokens[0], tokens[1:]
        if tag in SKIPPED_TAGS or tag.startswith("PARAMS_"):
            continue
        if tag not in _VERTEX and tag not in _EDGE:
            raise DataError(path, f"unknown tag {tag!r}", number)
        count, tag_dim = _VERTEX[tag] if tag in _VERTEX else _EDGE[tag]
        if dim is not None and tag_dim != dim:
            raise DataError(path, f"{tag} in a {dim}D file: 2D and 3D elements are mixed", number)
        dim = tag_dim
        if len(rest) != count:
            raise DataError(path, f"{tag} needs {count} fields after the tag, got {len(rest)}", number)
        if tag in _VERTEX:
            vid = parse_index(rest[0], path, number)
            if vid in vertices:
                raise DataError(path, f"vertex {vid} defined twice", number)
            vertices[vid] = _pose(parse_numbers(rest[1:], path, number), dim, path, number)
            continue
        i, j = parse_index(rest[0], path, number), parse_index(rest[1], path, number)
        if i == j:
            raise DataError(path, f"edge from vertex {i} to itself", number)
        values = parse_numbers(rest[2:], path, number)
        n_pose = 3 if dim == 2 else 7
        T = _pose(values[:n_pose], dim, path, number)
        info = information_from_upper(values[n_pose:], 3 * (dim - 1), translation_first=dim == 3)
        edges.append((number, i, j, T, info))
    if not vertices and not edges:
        raise DataError(path, "no VERTEX_SE2, VERTEX_SE3:QUAT, EDGE_SE2 or EDGE_SE3:QUAT lines")
    ids = sorted(vertices) if vertices else sorted({vid for _, i, j, _, _ in edges for vid in (i, j)})
    index = {vid: k for k, vid in enumerate(ids)}
    constraints = []
    for number, i, j, T, info in edges:
        for vid in (i, j):
            if vid not in index:
                raise DataError(path, f"edge refers to vertex {vid}, which is not defined", number)
        a, b = index[i], index[j]
        kind = "odometry" if abs(a - b) == 1 else "loop"
        constraints.append(Constraint(a, b, T, info, kind, "g2o", 1.0))
    if vertices:
        return PoseGraph(np.stack([vertices[vid] for vid in ids]), tuple(constraints))
    try:
        poses = spanning_tree_poses(len(ids), constraints, np.eye(dim + 1))
    except ValueError as exc:
        raise DataError(path, f"no vertices, and the edges cannot place every node: {exc}") from None
    print(f"{path}: no vertex lines; initial guess composed along the edges from vertex {ids[0]} "
          "(odometry chain first)", file=sys.stderr)  # fmt: skip
    return PoseGraph(poses, tuple(constraints))
