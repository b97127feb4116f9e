"""The geometry 2D ICP aligns onto: a scan's end points, their local line normals, and the target
triple (points, nearest-neighbour index, normals) that ``frontend.scan_matching`` queries (built
once per scan and cached by its users: the same targets are tried again and again)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from loopgraph.frontend.nearest_grid import NearestGrid, grid
from loopgraph.frontend.types import LaserScan

__all__ = ["IcpTarget", "icp_target", "line_normals", "scan_points"]


def scan_points(scan: LaserScan, min_range: float = 0.05) -> np.ndarray:
    """End points of the beams that returned (``min_range < r < max_range``), shape (P, 2) [m]."""
    ok = (scan.ranges > min_range) & (scan.ranges < scan.max_range * 0.999)
    r, a = scan.ranges[ok], scan.angles[ok]
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


def line_normals(points: np.ndarray, tree: cKDTree, neighbours: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals of the local line through each point and a validity mask.

    Parameters
    ----------
    points : ndarray, shape (P, 2)
    tree : cKDTree
        Tree over ``points``.
    neighbours : int
        Points (itself included) of each local fit.

    Returns
    -------
    normals : ndarray, shape (P, 2)
    valid : ndarray, shape (P,), bool
        False where the neighbourhood is not line-like (smallest/largest spread > 0.3).
    """
    k = min(neighbours, len(points))
    _, idx = tree.query(points, k=k)
    idx = idx.reshape(len(points), k)
    local = points[idx] - points[idx].mean(axis=1, keepdims=True)
    cov = np.einsum("pki,pkj->pij", local, local)
    values, vectors = np.linalg.eigh(cov)
    normals = vectors[:, :, 0]
    valid = (values[:, 0] <= 0.09 * np.maximum(values[:, 1], 1e-12)) & (k >= 3)
    return normals, valid


IcpTarget = tuple[np.ndarray, NearestGrid, tuple[np.ndarray, np.ndarray]]
"""An ICP target: end points (Q, 2) [m], their ``NearestGrid`` (ICP's correspondence search), and
their ``line_normals`` (normals, valid)."""


def icp_target(
    points: np.ndarray, tree: cKDTree | None = None, normals: tuple[np.ndarray, np.ndarray] | None = None
) -> IcpTarget:
    """The ICP target of ``points`` (Q, 2) [m]: the tree (for the normals and the grid's ties) and
    the normals built where not given."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    tree = tree if tree is not None else cKDTree(points)
    return points, grid(points, tree), normals if normals is not None else line_normals(points, tree)
