"""Exact gated nearest neighbour of 2-D points by sorted strips, compiled with numba.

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

The points are cut into vertical strips ``strip`` metres wide, each sorted by y. A query
searches its own strip, then the strips to either side, nearest first, each outwards from the
query's y, and stops on each side as soon as the next strip (or point) cannot be closer than
the best so far or than the gate. Strips rather than square cells: an empty neighbourhood (a
query far from every point, common at ICP's wide first gates) costs one binary search a strip
instead of one look-up a cell, and the memory grows with the points and the scan's width only.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["NearestGrid"]

_SLACK = 1e-9  # [m] bounds are lowered by this: rounding can never skip a closer point


@numba.njit(cache=True, nogil=True)
def _scan_strip(qx, qy, xs, ys, ids, lo, hi, best2, best, missing):
    """Best ``(d2, id)`` after the points ``lo:hi`` of one y-sorted strip, searched outwards
    from ``qy``: stops in each direction at the first point whose y alone is too far."""
    start = np.searchsorted(ys[lo:hi], qy) + lo
    for i in range(start, hi):  # upwards
        dy = qy - ys[i]
        if dy < 0.0 and (-dy - _SLACK) > 0.0 and (-dy - _SLACK) * (-dy - _SLACK) >= best2:
            break
        dx = qx - xs[i]
        d2 = dx * dx + dy * dy
        if d2 < best2 or (d2 == best2 and best != missing and ids[i] < best):
            best2, best = d2, ids[i]
    for i in range(start - 1, lo - 1, -1):  # downwards
        dy = qy - ys[i]
        if dy > 0.0 and (dy - _SLACK) > 0.0 and (dy - _SLACK) * (dy - _SLACK) >= best2:
            break
        dx = qx - xs[i]
        d2 = dx * dx + dy * dy
        if d2 < best2 or (d2 == best2 and best != missing and ids[i] < best):
            best2, best = d2, ids[i]
    return best2, best


@numba.njit(cache=True, nogil=True)
def _query(queries, gate, xs, ys, ids, starts, origin_x, strip, y_min, y_max, missing):
    """Nearest point within ``gate`` of each query row; see ``NearestGrid.query``."""
    n = queries.shape[0]
    strips = len(starts) - 1
    dist = np.full(n, np.inf)
    idx = np.full(n, missing, dtype=np.int64)
    if len(xs) == 0:
        return dist, idx
    gate2 = gate * gate
    for q in range(n):
        qx, qy = queries[q, 0], queries[q, 1]
        fx = (qx - origin_x) / strip
        reach = gate / strip + 2.0
        if not (fx > -reach and fx < strips + reach and qy > y_min - gate - 1.0 and qy < y_max + gate + 1.0):
            continue  # farther than the gate from every point (and not NaN)
        ix = int(np.floor(fx))
        ex = (fx - ix) * strip  # [m] to the own strip's left side; strip - ex to its right
        best2, best = gate2, missing
        if ix >= 0 and ix < strips:
            best2, best = _scan_strip(qx, qy, xs, ys, ids, starts[ix], starts[ix + 1], best2, best, missing)
        right, left = True, True
        c = 1
        while right or left:
            bound = (c - 1) * strip - _SLACK
            if right:
                b = bound + (strip - ex)
                if b > 0.0 and b * b >= best2:
                    right = False
                elif ix + c >= strips:
                    right = False
                elif ix + c >= 0:
                    k = ix + c
                    best2, best = _scan_strip(qx, qy, xs, ys, ids, starts[k], starts[k + 1], best2, best, missing)
            if left:
                b = bound + ex
                if b > 0.0 and b * b >= best2:
                    left = False
                elif ix - c < 0:
                    left = False
                elif ix - c < strips:
                    k = ix - c
                    best2, best = _scan_strip(qx, qy, xs, ys, ids, starts[k], starts[k + 1], best2, best, missing)
            c += 1
        if best != missing:
            dist[q], idx[q] = np.sqrt(best2), best
    return dist, idx


class NearestGrid:
    """Exact nearest neighbour within a gate over fixed 2-D points (``cKDTree.query`` with k=1).

    Parameters
    ----------
    points : ndarray, shape (Q, 2)
        The points searched [m]; Q may be 0.
    strip : float
        Width of the strips [m]: narrow strips scan fewer points a query, wide ones fewer strips.
    """

    def __init__(self, points: np.ndarray, strip: float = 0.3):
        points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if not np.isfinite(points).all():
            raise ValueError("NearestGrid: points must be finite")
        self.n = len(points)
        self.strip = float(strip)
        self.origin_x = float(points[:, 0].min()) if self.n else 0.0
        self.y_min = float(points[:, 1].min()) if self.n else 0.0
        self.y_max = float(points[:, 1].max()) if self.n else 0.0
        column = np.floor((points[:, 0] - self.origin_x) / self.strip).astype(np.int64)
        order = np.lexsort((points[:, 1], column))  # by strip, then y
        strips = int(column.max()) + 1 if self.n else 0
        self.starts = np.searchsorted(column[order], np.arange(strips + 1)).astype(np.int64)
        self.xs = np.ascontiguousarray(points[order, 0])
        self.ys = np.ascontiguousarray(points[order, 1])
        self.ids = order.astype(np.int64)

    def query(self, x: np.ndarray, distance_upper_bound: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
        """Nearest point within ``distance_upper_bound`` of each row of ``x``, as ``cKDTree.query``.

        Parameters
        ----------
        x : ndarray, shape (N, 2)
            Query points [m].
        distance_upper_bound : float
            The gate [m]: only points closer than it count; finite.

        Returns
        -------
        dist : ndarray, shape (N,)
            Distance to the nearest point [m], ``inf`` where none is within the gate.
        idx : ndarray, shape (N,), int64
            Its index into ``points``, ``len(points)`` where none.
        """
        gate = float(distance_upper_bound)
        if not np.isfinite(gate):
            raise ValueError("NearestGrid.query: distance_upper_bound must be finite")
        x = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 2)
        return _query(
            x, gate, self.xs, self.ys, self.ids, self.starts, self.origin_x, self.strip, self.y_min, self.y_max, self.n
        )
