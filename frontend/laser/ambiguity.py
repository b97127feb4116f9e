"""Uniqueness test of an ICP alignment of method ``laser-bayes``: is another pose as good (issue 20)?

A corridor with doors or pillars at a regular spacing matches a scan equally well at several
poses along its axis: ICP converges to one of them with a perfect fit, the translation
information is well conditioned (the features constrain the axis locally), and the odometry
gate, whose sigma grows with the path across the loop, passes an alias a few metres off. On
Freiburg 079 (seed 0) two appearance-verified loops 2030 -> 655 and 2031 -> 655 were 3.4 m off
along such a corridor (inliers 0.76-0.80), and the tracking followed them with 18 loops, all
3.4 m off (``docs/benchmarks/laser_bayes.md``, fourth session).

The test: after the best alignment ``T``, ICP is run again onto the same target from starts
displaced from ``T`` along the alignment's weakest translation direction (the eigenvector of the
smallest eigenvalue of the information's translation block, in the query's frame: the
corridor's axis), ``+-d`` for each offset ``d``. The alignment is *ambiguous* when one of these
runs converges farther than ``distance`` from ``T`` with an inlier fraction of at least
``ratio`` times ``T``'s and an RMSE within the fitness bound. This is the uniqueness test of
Olson's correlative scan matcher ("Real-time correlative scan matching", 2009: a match is
accepted only when its score peak is clearly above the next local maximum) with the peaks
found by ICP from displaced starts instead of an exhaustive grid, and the direction taken from
the normal equations as in Zhang et al.'s degeneracy analysis (LOAM, "On degeneracy of
optimization-based state estimation problems", 2016), where the eigenvector of the smallest
eigenvalue is the direction the solution is least sure of. A degenerate alignment is already
rejected by ``icp_max_condition``; this test catches the locally constrained but globally
repeated one.

Why only the weakest direction: across a corridor the walls bound the scan, and a displaced
start there slides back; the extra starts cost an ICP run each. Why ICP rather than a grid: the
target is already built (nearest-neighbour index and normals), and the batch
(``scan_matching.icp_2d_targets``) runs all alternatives of all tested alignments in one call.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from loopgraph.frontend.geometry import se2
from loopgraph.frontend.scan_geometry import IcpTarget
from loopgraph.frontend.scan_matching import IcpResult, icp_2d_targets

__all__ = ["alternative_starts", "ambiguous", "ambiguous_alignments", "weakest_direction"]


def weakest_direction(information: np.ndarray) -> np.ndarray:
    """Unit translation direction of least information, in the source (query) frame, shape (2,).

    ``information`` (3, 3) is in right tangent coordinates ``(x, y, theta)``
    (``IcpResult.information``); its translation block's eigenvector of the smallest eigenvalue.
    """
    _, vectors = np.linalg.eigh(np.asarray(information, dtype=np.float64)[:2, :2])
    return vectors[:, 0]


def alternative_starts(T: np.ndarray, information: np.ndarray, offsets: Sequence[float]) -> np.ndarray:
    """Starts displaced from ``T`` by ``+-d`` along ``weakest_direction``, shape (2 len(offsets), 3, 3).

    Parameters
    ----------
    T : ndarray, shape (3, 3)
        The alignment ``T_target_source``.
    information : ndarray, shape (3, 3)
        Its information (right tangent coordinates).
    offsets : sequence of float
        Displacements [m], each applied in both senses: ``T se2(+-d v, 0)``, ``v`` the direction.
    """
    v = weakest_direction(information)
    d = np.concatenate([np.asarray(offsets, dtype=np.float64), -np.asarray(offsets, dtype=np.float64)])
    return np.asarray(T, dtype=np.float64) @ se2(d * v[0], d * v[1], np.zeros_like(d))


def ambiguous(
    best: IcpResult, alternatives: Sequence[IcpResult], distance: float, ratio: float, max_rmse: float
) -> bool:
    """Whether an alternative converged farther than ``distance`` [m] from ``best`` with an inlier
    fraction of at least ``ratio`` times ``best``'s and an RMSE of at most ``max_rmse`` [m]."""
    t = best.T_target_source[:2, 2]
    return any(
        alt.converged
        and alt.inlier_fraction >= ratio * best.inlier_fraction
        and alt.rmse <= max_rmse
        and float(np.linalg.norm(alt.T_target_source[:2, 2] - t)) > distance
        for alt in alternatives
    )


def ambiguous_alignments(
    query_points: np.ndarray,
    alignments: Sequence[tuple[IcpTarget, IcpResult]],
    offsets: Sequence[float],
    distance: float,
    ratio: float,
    max_rmse: float,
    *,
    inlier_distance: float,
    screen: Sequence[tuple[int, float]] = (),
    coarse_stride: int = 1,
) -> list[bool]:
    """``ambiguous`` of each alignment of ``query_points`` onto its target, all runs in one batch.

    Parameters
    ----------
    query_points : ndarray, shape (P, 2)
        The query scan's end points [m].
    alignments : sequence of (IcpTarget, IcpResult)
        Each target and the alignment found onto it.
    offsets, distance, ratio, max_rmse
        As for ``alternative_starts`` and ``ambiguous``.
    inlier_distance, screen, coarse_stride
        As for ``scan_matching.icp_2d_targets``. Each target's batch also starts a run at its
        alignment itself (its result unused): the screen's duplicate test then stops a displaced
        run that slides back to the alignment, which cannot be an alternative.

    Returns
    -------
    list of bool, one per alignment.
    """
    if not alignments or len(offsets) == 0:
        return [False] * len(alignments)
    starts, target_of = [], []
    for j, (_, res) in enumerate(alignments):
        block = np.concatenate(
            [res.T_target_source[None], alternative_starts(res.T_target_source, res.information, offsets)]
        )
        starts.append(block)
        target_of += [j] * len(block)
    results = icp_2d_targets(
        query_points,
        [target for target, _ in alignments],
        np.concatenate(starts),
        np.asarray(target_of),
        inlier_distance=inlier_distance,
        screen=screen,
        coarse_stride=coarse_stride,
    )
    per = 1 + 2 * len(offsets)
    return [
        ambiguous(res, results[j * per + 1 : (j + 1) * per], distance, ratio, max_rmse)
        for j, (_, res) in enumerate(alignments)
    ]
