"""Exact gated nearest neighbour of 2-D points by sorted strips, compiled with numba.

ICP's correspondence search (``frontend.scan_matching``) asks, a few thousand times a call, for
the nearest target point within a gate of 0.3-2 m; ``scipy.spatial.cKDTree.query`` costs
0.4-0.6 us a point there plus 12 us a call, and was 55 % of method ``laser-bayes``'s time
(``docs/benchmarks/laser_bayes.md``, issue 20). This answers the same question as
``cKDTree.query(x, distance_upper_bound=gate)`` (k = 1), exactly: a point counts when its
squared distance ``dx * dx + dy * dy`` is below ``gate * gate`` (strictly, as scipy's), the
distance returned is the square root of that sum, as scipy computes it (bit-identical), and a
query with no point within the gate gets ``inf`` and the index ``len(points)``. On an exact tie
(two points at the same squared distance, which happens: ACES, seed 0, its 26th ICP call) the
tree returns whichever it meets first, so those queries are put to the grid's ``cKDTree``
(built anyway for the line normals): the answers are the tree's in every case.

The points are cut into vertical strips ``strip`` metres wide, each sorted by y. A query
searches its own strip, then the strips to either side, nearest first, each outwards from the
query's y, and stops on each side as soon as the next strip (or point) cannot be closer than
the best so far or than the gate. Strips rather than square cells: an empty neighbourhood (a
query far from every point, common at ICP's wide first gates) costs one binary search a strip
instead of one look-up a cell, and the memory grows with the points and the scan's width only.

``stack`` puts several indexes into one, so that ICP's batch onto several targets makes one
compiled call an iteration whatever the number of targets (a call costs about 5 us, a tree
query 12 us besides its points).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numba
import numpy as np
from scipy.spatial import cKDTree

__all__ = ["NearestGrid", "StackedGrids", "grid", "query_stacked", "stack"]

_SLACK = 1e-9  # [m] bounds are lowered by this: rounding can never skip a closer point
# [m] default strip width: 0.7 and 1.0 m were the fastest of 0.1-4 m on the method's queries of
# the four CARMEN logs replayed (within 5 % of each other), 0.7 on the slowest log, Freiburg 079
# (docs/benchmarks/laser_bayes.md, seventh session)
STRIP = 0.7


class NearestGrid(NamedTuple):
    """The strips of one point set (``grid``); fields in the order of their sort.

    Attributes
    ----------
    xs, ys : ndarray, shape (Q,)
        The points' coordinates [m], sorted by strip, then y.
    ids : ndarray, shape (Q,), int64
        Each sorted point's index into the points given.
    starts : ndarray, shape (S + 1,), int64
        First sorted point of each of the S strips, then Q.
    origin_x : float
        Left side of strip 0 (the smallest x) [m].
    y_min, y_max : float
        The points' y extent [m].
    strip : float
        Strip width [m].
    tree : cKDTree
        Tree over the points, asked where two points tie.
    """

    xs: np.ndarray
    ys: np.ndarray
    ids: np.ndarray
    starts: np.ndarray
    origin_x: float
    y_min: float
    y_max: float
    strip: float
    tree: cKDTree

    def query(self, x: np.ndarray, distance_upper_bound: float) -> tuple[np.ndarray, np.ndarray]:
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
            Its index into the points, their number where none.
        """
        x = np.asarray(x, dtype=np.float64).reshape(1, -1, 2)
        dist, idx = query_stacked(stack([self]), x, np.zeros(1, dtype=np.int64), distance_upper_bound)
        return dist[0], idx[0]


def grid(points: np.ndarray, tree: cKDTree | None = None, strip: float = STRIP) -> NearestGrid:
    """The ``NearestGrid`` of ``points`` (Q, 2) [m], Q >= 0, with strips ``strip`` metres wide;
    ``tree`` is a ``cKDTree`` over ``points``, built where not given."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if not np.isfinite(points).all():
        raise ValueError("NearestGrid: the points must be finite")
    tree = tree if tree is not None else cKDTree(points)
    if len(points) == 0:
        empty, none = np.zeros(0), np.zeros(0, dtype=np.int64)
        return NearestGrid(empty, empty, none, np.zeros(1, dtype=np.int64), 0.0, 0.0, 0.0, strip, tree)
    origin_x = float(points[:, 0].min())
    column = np.floor((points[:, 0] - origin_x) / strip).astype(np.int64)
    order = np.lexsort((points[:, 1], column))  # by strip, then y
    starts = np.searchsorted(column[order], np.arange(int(column.max()) + 2))
    return NearestGrid(
        np.ascontiguousarray(points[order, 0]),
        np.ascontiguousarray(points[order, 1]),
        order.astype(np.int64),
        starts.astype(np.int64),
        origin_x,
        float(points[:, 1].min()),
        float(points[:, 1].max()),
        float(strip),
        tree,
    )


class StackedGrids(NamedTuple):
    """Several ``NearestGrid`` in one set of arrays (``stack``); T grids.

    Attributes
    ----------
    xs, ys, ids : ndarray, shape (sum Q,)
        The grids' sorted points, one after the other (``ids`` within their own grid).
    starts : ndarray, shape (sum (S + 1),), int64
        The grids' strip starts, as indexes into the stacked points.
    first_strip : ndarray, shape (T + 1,), int64
        Where each grid's strip starts begin in ``starts``.
    sizes : ndarray, shape (T,), int64
        Points of each grid (its "no neighbour" index).
    bounds : ndarray, shape (T, 3)
        Each grid's ``origin_x, y_min, y_max`` [m].
    strip : float
        The strip width of all of them [m].
    trees : tuple of cKDTree
        The grids' trees.
    """

    xs: np.ndarray
    ys: np.ndarray
    ids: np.ndarray
    starts: np.ndarray
    first_strip: np.ndarray
    sizes: np.ndarray
    bounds: np.ndarray
    strip: float
    trees: tuple


def stack(grids: Sequence[NearestGrid]) -> StackedGrids:
    """The ``StackedGrids`` of ``grids`` (at least one, all of one strip width)."""
    strip = grids[0].strip
    if any(g.strip != strip for g in grids):
        raise ValueError("stack: the grids have different strip widths")
    sizes = np.array([len(g.xs) for g in grids], dtype=np.int64)
    point_at = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    return StackedGrids(
        np.concatenate([g.xs for g in grids]),
        np.concatenate([g.ys for g in grids]),
        np.concatenate([g.ids for g in grids]),
        np.concatenate([g.starts + at for g, at in zip(grids, point_at, strict=True)]),
        np.concatenate([[0], np.cumsum([len(g.starts) for g in grids])]).astype(np.int64),
        sizes,
        np.array([[g.origin_x, g.y_min, g.y_max] for g in grids], dtype=np.float64).reshape(-1, 3),
        float(strip),
        tuple(g.tree for g in grids),
    )


def query_stacked(
    grids: StackedGrids, queries: np.ndarray, grid_of: np.ndarray, gate: float
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest point within ``gate`` of each query, each row of queries in its own grid.

    Parameters
    ----------
    grids : StackedGrids
    queries : ndarray, shape (K, P, 2)
        Query points [m], K rows of P.
    grid_of : ndarray, shape (K,), int
        Index into ``grids`` of each row's grid.
    gate : float
        Only points closer than this count [m]; finite.

    Returns
    -------
    dist : ndarray, shape (K, P)
        Distance to the nearest point [m], ``inf`` where none is within the gate.
    idx : ndarray, shape (K, P), int64
        Its index within its grid's points, that grid's point count where none.
    """
    gate = float(gate)
    if not np.isfinite(gate):
        raise ValueError("query_stacked: the gate must be finite")
    queries = np.ascontiguousarray(queries, dtype=np.float64)
    grid_of = np.ascontiguousarray(grid_of, dtype=np.int64)
    dist, idx, tied = _query(queries, grid_of, gate, *grids[:-1])
    for k, p in zip(*np.nonzero(tied), strict=True):  # rare: the tree's choice between the two
        dist[k, p], idx[k, p] = grids.trees[grid_of[k]].query(queries[k, p], distance_upper_bound=gate)
    return dist, idx


@numba.njit(cache=True, nogil=True)
def _in_strip(qx, qy, xs, ys, ids, lo, hi, best2, best, tie, none):
    """Best ``(d2, id, tie)`` after the points ``lo:hi`` of one y-sorted strip, searched outwards
    from ``qy``; stops in each direction at the first point whose y alone is too far. ``tie``:
    another point is as near as the best."""
    a, b = lo, hi  # binary search: the first point with y >= qy
    while a < b:
        m = (a + b) >> 1
        if ys[m] < qy:
            a = m + 1
        else:
            b = m
    for start, stop, step in ((a, hi, 1), (a - 1, lo - 1, -1)):  # upwards, then downwards
        for i in range(start, stop, step):
            dy = qy - ys[i]
            far = abs(dy) - _SLACK  # y alone: every later point of this direction is farther
            if far > 0.0 and far * far >= best2:
                break
            dx = qx - xs[i]
            d2 = dx * dx + dy * dy
            if d2 < best2:
                best2, best, tie = d2, ids[i], False
            elif d2 == best2 and best != none:
                tie = True
    return best2, best, tie


@numba.njit(cache=True, nogil=True)
def _query(queries, grid_of, gate, xs, ys, ids, starts, first_strip, sizes, bounds, strip):
    """``query_stacked``'s loop, arguments as there (``grids`` spread out, without the trees);
    also returns where the nearest point ties with another, (K, P) bool."""
    K, P = queries.shape[0], queries.shape[1]
    dist = np.full((K, P), np.inf)
    idx = np.empty((K, P), dtype=np.int64)
    tied = np.zeros((K, P), dtype=np.bool_)
    gate2 = gate * gate
    reach = gate / strip + 2.0  # [strips] farther from every strip than this is beyond the gate
    for k in range(K):
        g = grid_of[k]
        none = sizes[g]
        s0 = first_strip[g]
        strips = first_strip[g + 1] - s0 - 1
        origin_x, y_min, y_max = bounds[g, 0], bounds[g, 1], bounds[g, 2]
        for p in range(P):
            idx[k, p] = none
            qx, qy = queries[k, p, 0], queries[k, p, 1]
            fx = (qx - origin_x) / strip
            if not (
                fx > -reach and fx < strips + reach and qy > y_min - gate - 1.0 and qy < y_max + gate + 1.0
            ):
                continue  # beyond the gate from every point (or NaN)
            ix = int(np.floor(fx))
            ex = (fx - ix) * strip  # [m] to the own strip's left side, strip - ex to its right
            best2, best, tie = gate2, none, False
            if ix >= 0 and ix < strips:
                best2, best, tie = _in_strip(
                    qx, qy, xs, ys, ids, starts[s0 + ix], starts[s0 + ix + 1], best2, best, tie, none
                )
            right, left = True, True
            c = 1
            while right or left:
                bound = (c - 1) * strip - _SLACK  # [m] at least this far besides the side distance
                if right:
                    b = bound + (strip - ex)
                    if (b > 0.0 and b * b >= best2) or ix + c >= strips:
                        right = False
                    elif ix + c >= 0:
                        j = s0 + ix + c
                        best2, best, tie = _in_strip(
                            qx, qy, xs, ys, ids, starts[j], starts[j + 1], best2, best, tie, none
                        )
                if left:
                    b = bound + ex
                    if (b > 0.0 and b * b >= best2) or ix - c < 0:
                        left = False
                    elif ix - c < strips:
                        j = s0 + ix - c
                        best2, best, tie = _in_strip(
                            qx, qy, xs, ys, ids, starts[j], starts[j + 1], best2, best, tie, none
                        )
                c += 1
            if best != none:
                dist[k, p], idx[k, p], tied[k, p] = np.sqrt(best2), best, tie
    return dist, idx, tied
