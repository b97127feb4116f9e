"""ICP checks of method ``laser-bayes``: which alignment of a query scan becomes a match (issue 20).

Two searches align a query onto stored scans: the appearance check (the scans of the nodes the
inference ranks first, from ``icp_start_degrees`` rotations, ``verify_groups``) and the tracking
(from the pose an accepted loop and the odometry predict, ``tracked_alignment``). Both batch
their ICP runs (``scan_matching.icp_2d_multistart_targets`` / ``icp_2d_targets``) and keep, of
the alignments that pass the fitness and degeneracy bounds and the odometry gate, the one with
the most inliers (``best_alignment``). Pure functions of the method's configuration, its
``OdometryRecord`` and its ``IcpTargets``; the method times them and makes the hypotheses.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from loopgraph.frontend.laser.config import LaserBayesConfig
from loopgraph.frontend.laser.local_submap import IcpTargets
from loopgraph.frontend.laser.odometry_record import OdometryRecord
from loopgraph.frontend.laser.verification import icp_fit_accepted
from loopgraph.frontend.scan_matching import IcpResult, icp_2d_multistart_targets, icp_2d_targets

__all__ = ["best_alignment", "tracked_alignment", "verify_groups"]


def best_alignment(
    config: LaserBayesConfig,
    odometry: OdometryRecord,
    slot_query: int,
    attempts: Iterable[tuple[int, IcpResult]],
    min_inliers: float | None = None,
) -> tuple[int, IcpResult] | None:
    """Of ICP ``attempts`` ``(target slot, IcpResult)`` of the query slot, the one with the most
    inliers among those that pass the fitness bounds (``min_inliers`` in place of the configured
    one when given) and the odometry gate; None when none does."""
    best: tuple[int, IcpResult] | None = None
    for slot, res in attempts:
        ok = icp_fit_accepted(res, config, min_inliers)
        if ok and np.isfinite(odometry.gate):
            ok = not odometry.chi2(slot_query, slot, res.T_target_source) > odometry.gate
        if ok and (best is None or res.inlier_fraction > best[1].inlier_fraction):
            best = (slot, res)
    return best


def verify_groups(
    config: LaserBayesConfig,
    odometry: OdometryRecord,
    targets: IcpTargets,
    query_points: np.ndarray,
    groups: Sequence[Sequence[int]],
    slot_query: int,
    n_mapped: int,
) -> list[tuple[int, IcpResult] | None]:
    """The appearance check: the best alignment onto each group's slots (None: all fail).

    A group is a node's candidate scans, each aligned onto as its local submap with
    ``icp_submap_scans``; slots the odometry excludes (``icp_prefilter``) are not tried. All
    groups go into one batch, also those after the one whose match is accepted: the first node
    is rarely it (10 of the 96 loops the appearance search accepted on the four logs and the
    synthetic world, seed 0), and one batch costs less than two.

    Parameters
    ----------
    query_points : ndarray, shape (P, 2)
        The query scan's end points [m].
    groups : sequence of sequence of int
        Candidate slots per node, in the order the result follows.
    slot_query, n_mapped : int
        The query's slot; slots below ``n_mapped`` are mapped.
    """
    c = config
    coarse_stride = max(1, len(query_points) // c.icp_coarse_points) if c.icp_coarse_points else 1
    tried = [[int(s) for s in slots] for slots in groups]
    if c.icp_prefilter:
        excluded = iter(odometry.excludes(slot_query, [s for slots in tried for s in slots]).tolist())
        # excluded is shared: each group takes its own slots' flags from it
        tried = [[s for s, out in zip(slots, excluded, strict=False) if not out] for slots in tried]
    flat = [slot for slots in tried for slot in slots]
    results = icp_2d_multistart_targets(
        query_points,
        [targets.around(slot, c.icp_submap_scans, n_mapped) for slot in flat],
        np.radians(c.icp_start_degrees),
        inlier_distance=c.icp_inlier_distance,
        screen=c.icp_screen,
        coarse_stride=coarse_stride,
        fraction_screen=c.icp_fraction_screen,
    )
    attempts = iter(zip(flat, results, strict=True))
    return [best_alignment(c, odometry, slot_query, [next(attempts) for _ in slots]) for slots in tried]


def tracked_alignment(
    config: LaserBayesConfig,
    odometry: OdometryRecord,
    targets: IcpTargets,
    query_points: np.ndarray,
    predicted: Sequence[tuple[int, np.ndarray]],
    slot_query: int,
    n_mapped: int,
) -> tuple[int, IcpResult, float] | None:
    """The tracking's check: one ICP run per predicted target, from its predicted pose.

    Each target is aligned onto as its local submap with ``track_submap_scans``; an alignment
    that ends farther than ``track_max_shift`` from its prediction is dropped (0: none is), the
    rest go to ``best_alignment`` with ``track_min_inliers``.

    Parameters
    ----------
    predicted : sequence of (int, ndarray (3, 3))
        Target slot and predicted ``T_target_query`` (``revisits.track_prediction``), non-empty.

    Returns
    -------
    (int, IcpResult, float) or None
        The target slot, its alignment and the alignment's distance from its prediction [m].
    """
    c = config
    slots = [slot for slot, _ in predicted]
    results = icp_2d_targets(
        query_points,
        [targets.around(slot, c.track_submap_scans, n_mapped) for slot in slots],
        np.stack([T_init for _, T_init in predicted]),
        np.arange(len(slots)),
        inlier_distance=c.icp_inlier_distance,
    )
    shifts = {
        slot: float(np.linalg.norm(res.T_target_source[:2, 2] - T_init[:2, 2]))
        for (slot, T_init), res in zip(predicted, results, strict=True)
    }
    near = [
        (slot, res)
        for slot, res in zip(slots, results, strict=True)
        if not c.track_max_shift or shifts[slot] <= c.track_max_shift
    ]
    best = best_alignment(c, odometry, slot_query, near, c.track_min_inliers)
    return None if best is None else (*best, shifts[best[0]])
