"""Exact gated nearest neighbour of 2-D points by a hashed uniform grid, compiled with numba.

ICP's correspondence search (``frontend.scan_matching``) asks, a few thousand times a call, for
the nearest target point within a gate of 0.3-2 m; ``scipy.spatial.cKDTree.query`` costs
0.4-0.6 us a point there plus 12 us a call, and was 55 % of method ``laser-bayes``'s time
(``docs/benchmarks/laser_bayes.md``, issue 20). ``NearestGrid.query`` answers the same question
as ``cKDTree.query(x, distance_upper_bound=gate)`` (k = 1), exactly: a point counts when its
squared distance ``dx * dx + dy * dy`` is below ``gate * gate`` (strictly, as scipy), the
distance returned is the square root of that sum, as scipy computes it (bit-identical), and a
query with no point within the gate gets ``inf`` and the index ``len(points)``. Only on exact
ties between two target points may the index differ from the tree's (this one returns the
smaller index; the tree whichever it meets first).

The grid's cells (``cell`` metres wide) are kept in an open-addressing hash table over the
occupied cells only, so its memory grows with the points, not with the scan's 80 m extent
(the method keeps a target for every stored scan). A query visits square rings of cells around
its own, nearest first, and stops when the next ring cannot hold a point closer than the best so
far or than the gate.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["NearestGrid"]

_EMPTY = -1
_HASH = np.uint64(0x9E3779B97F4A7C15)  # Fibonacci hashing of the cell key
_SLACK = 1e-9  # [m] ring bounds are lowered by this: rounding can never skip a closer point


@numba.njit(cache=True, nogil=True)
def _slot(key: int, keys: np.ndarray, shift: int) -> int:
    """Slot of ``key`` in the hash table ``keys`` (linear probing), or of the empty slot ending it."""
    mask = len(keys) - 1
    h = int((np.uint64(key) * _HASH) >> np.uint64(shift)) & mask
    while keys[h] != key and keys[h] != _EMPTY:
        h = (h + 1) & mask
    return h


@numba.njit(cache=True, nogil=True)
def _build(cell_x: np.ndarray, cell_y: np.ndarray, rows: int, size: int):
    """Hash table of the occupied cells of points sorted by cell key ``cell_x * rows + cell_y``.

    Returns the table's keys, (size,) int64 (``_EMPTY`` where free), and each slot's first and
    one-past-last point, (size,) int64 each.
    """
    shift = 64 - int(np.log2(size))
    keys = np.full(size, _EMPTY, dtype=np.int64)
    first = np.zeros(size, dtype=np.int64)
    last = np.zeros(size, dtype=np.int64)
    for i in range(len(cell_x)):
        key = cell_x[i] * rows + cell_y[i]
        h = _slot(key, keys, shift)
        if keys[h] == _EMPTY:
            keys[h], first[h] = key, i
        last[h] = i + 1
    return keys, first, last


@numba.njit(cache=True, nogil=True)
def _query(
    queries: np.ndarray,
    gate: float,
    xs: np.ndarray,
    ys: np.ndarray,
    ids: np.ndarray,
    keys: np.ndarray,
    first: np.ndarray,
    last: np.ndarray,
    origin_x: float,
    origin_y: float,
    cell: float,
    columns: int,
    rows: int,
    missing: int,
):
    """Nearest point within ``gate`` of each query row; see ``NearestGrid.query``."""
    n = queries.shape[0]
    dist = np.full(n, np.inf)
    idx = np.full(n, missing, dtype=np.int64)
    if len(xs) == 0:
        return dist, idx
    shift = 64 - int(np.log2(len(keys)))
    gate2 = gate * gate
    max_ring = int(gate / cell) + 2  # ring r > gate / cell + 1 lies wholly beyond the gate
    for q in range(n):
        qx, qy = queries[q, 0], queries[q, 1]
        fx, fy = (qx - origin_x) / cell, (qy - origin_y) / cell
        if not (fx > -max_ring and fx < columns + max_ring and fy > -max_ring and fy < rows + max_ring):
            continue  # farther than the gate from every cell (and not NaN)
        ix, iy = int(np.floor(fx)), int(np.floor(fy))
        # distance from the query to its own cell's nearest side: ring r is at least
        # (r - 1) * cell + edge away
        ex, ey = fx - ix, fy - iy
        edge = min(min(ex, 1.0 - ex), min(ey, 1.0 - ey)) * cell
        best2, best = gate2, missing
        for r in range(max_ring + 1):
            if r > 0:
                bound = (r - 1) * cell + edge - _SLACK
                if bound > 0.0 and bound * bound >= best2:
                    break
            y_lo, y_hi = max(iy - r, 0), min(iy + r, rows - 1)
            x_lo, x_hi = max(ix - r, 0), min(ix + r, columns - 1)
            for cx in range(x_lo, x_hi + 1):
                on_side = cx == ix - r or cx == ix + r
                step = 1 if on_side or r == 0 else 2 * r
                cy = iy - r if on_side or r == 0 else iy - r
                while cy <= iy + r:
                    if cy >= y_lo and cy <= y_hi:
                        h = _slot(cx * rows + cy, keys, shift)
                        if keys[h] != _EMPTY:
                            for i in range(first[h], last[h]):
                                dx = qx - xs[i]
                                dy = qy - ys[i]
                                d2 = dx * dx + dy * dy
                                if d2 < best2 or (d2 == best2 and best != missing and ids[i] < best):
                                    best2, best = d2, ids[i]
                    cy += step
        if best != missing:
            dist[q], idx[q] = np.sqrt(best2), best
    return dist, idx


class NearestGrid:
    """Exact nearest neighbour within a gate over fixed 2-D points (``cKDTree.query`` with k=1).

    Parameters
    ----------
    points : ndarray, shape (Q, 2)
        The points searched [m]; Q may be 0.
    cell : float
        Cell width [m]. Small cells scan fewer points a query, large ones fewer cells.
    """

    def __init__(self, points: np.ndarray, cell: float = 0.15):
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if not np.isfinite(points).all():
            raise ValueError("NearestGrid: points must be finite")
        self.n = len(points)
        self.cell = float(cell)
        origin = points.min(axis=0) if self.n else np.zeros(2)
        cells = np.floor((points - origin) / self.cell).astype(np.int64)
        self.columns, self.rows = (int(v) + 1 for v in (cells.max(axis=0) if self.n else (0, 0)))
        order = np.argsort(cells[:, 0] * self.rows + cells[:, 1], kind="stable")
        self.origin_x, self.origin_y = (float(v) for v in origin)
        self.xs = np.ascontiguousarray(points[order, 0])
        self.ys = np.ascontiguousarray(points[order, 1])
        self.ids = order.astype(np.int64)
        size = 1 << max(3, int(2 * max(self.n, 1) - 1).bit_length())  # at least 2x the cells
        self.keys, self.first, self.last = _build(cells[order, 0], cells[order, 1], self.rows, size)

    def query(self, x: np.ndarray, distance_upper_bound: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """Nearest point within ``distance_upper_bound`` of each row of ``x``, as ``cKDTree.query``.

        Parameters
        ----------
        x : ndarray, shape (N, 2)
            Query points [m].
        distance_upper_bound : float
            The gate [m]: only points whose distance is below it count; finite.

        Returns
        -------
        dist : ndarray, shape (N,)
            Distance to the nearest point [m], ``inf`` where none is within the gate.
        idx : ndarray, shape (N,), intp
            Its index into ``points``, ``len(points)`` where none.
        """
        gate = float(distance_upper_bound)
        if not np.isfinite(gate):
            raise ValueError("NearestGrid.query: distance_upper_bound must be finite")
        x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 2)
        return _query(
            x,
            gate,
            self.xs,
            self.ys,
            self.ids,
            self.keys,
            self.first,
            self.last,
            self.origin_x,
            self.origin_y,
            self.cell,
            self.columns,
            self.rows,
            self.n,
        )
