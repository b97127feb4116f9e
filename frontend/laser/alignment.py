"""ICP checks of method ``laser-bayes``: which alignment of a query scan becomes a match (issue 20).

Two searches align a query onto stored scans: the appearance check (the scans of the nodes the
inference ranks first, from ``icp_start_degrees`` rotations, ``verify_groups``) and the tracking
(from the pose an accepted loop and the odometry predict, ``tracked_alignment``). Both batch
their ICP runs (``icp_multistart.icp_2d_multistart_targets`` / ``scan_matching.icp_2d_targets``) and keep, of
the alignments that pass the fitness and degeneracy bounds and the odometry gate, the one with
the most inliers (``best_alignment``). The appearance check can also drop an alignment that
is not unique (another pose onto the same target, or another place, fits about as well: the
options ``icp_ambiguity_offsets`` and ``icp_place_ratio``, issue 20, fifth session). Pure
functions of the method's configuration, its ``OdometryRecord`` and its ``IcpTargets``; the
method times them and makes the hypotheses.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from loopgraph.frontend.icp_multistart import icp_2d_multistart_targets
from loopgraph.frontend.laser.ambiguity import ambiguous_alignments
from loopgraph.frontend.laser.config import LaserBayesConfig
from loopgraph.frontend.laser.local_submap import IcpTargets
from loopgraph.frontend.laser.odometry_record import OdometryRecord
from loopgraph.frontend.laser.verification import icp_fit_accepted
from loopgraph.frontend.scan_matching import IcpResult, icp_2d_targets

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
    synthetic world, seed 0), and one batch costs less than two. With
    ``icp_ambiguity_offsets`` a group's alignment that another pose onto the same target fits
    about as well is dropped (``frontend.laser.ambiguity``; one more batch for all groups), and
    with ``icp_place_ratio`` one whose query fits another node's scan about as well at a pose
    the odometry gate excludes (``_aliased``; the candidates the prefilter skipped are aligned
    for it, in one more batch, only when a group passed).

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
    per_group = _align_groups(c, targets, query_points, tried, n_mapped, coarse_stride)
    found = [best_alignment(c, odometry, slot_query, group) for group in per_group]
    found = _unique(c, targets, query_points, found, n_mapped, coarse_stride)
    if not c.icp_place_ratio or not np.isfinite(odometry.gate) or all(f is None for f in found):
        return found
    # the place test needs every candidate's alignment, also those the prefilter skipped
    skipped = [
        [int(s) for s in slots if int(s) not in kept]
        for slots, kept in zip(groups, map(set, tried), strict=True)
    ]
    every = [
        group + more
        for group, more in zip(
            per_group, _align_groups(c, targets, query_points, skipped, n_mapped, coarse_stride), strict=True
        )
    ]
    return [
        None if f is not None and _aliased(c, odometry, slot_query, f[1], every[:k] + every[k + 1 :]) else f
        for k, f in enumerate(found)
    ]


def _align_groups(
    config: LaserBayesConfig,
    targets: IcpTargets,
    query_points: np.ndarray,
    groups: Sequence[Sequence[int]],
    n_mapped: int,
    coarse_stride: int,
) -> list[list[tuple[int, IcpResult]]]:
    """``(slot, IcpResult)`` of the multi-start alignment onto each slot of each group, one batch."""
    c = config
    flat = [slot for slots in groups for slot in slots]
    if not flat:
        return [[] for _ in groups]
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
    return [[next(attempts) for _ in slots] for slots in groups]


def _aliased(
    config: LaserBayesConfig,
    odometry: OdometryRecord,
    slot_query: int,
    best: IcpResult,
    others: Sequence[Sequence[tuple[int, IcpResult]]],
) -> bool:
    """Whether the query fits a place the odometry excludes about as well as its match: an
    alignment onto another node's scan (``others``, per node) passes the fitness bounds with at
    least ``icp_place_ratio`` of ``best``'s inliers and fails the odometry gate.

    Lowe's ratio test (the best match must be clearly better than the second best at another
    place; 0.8 in "Distinctive image features from scale-invariant keypoints", 2004) on the ICP
    fitness of the candidate places: when two places fit the scan about as well, neither the
    appearance nor the geometry tells them apart and only the odometry gate chose, whose sigma
    (2 % of the path) cannot separate twins a few metres apart (Freiburg 079, seed 0: scan 2031
    fits scan 655 with 0.80 of its points, 3.4 m off the truth and inside the gate, and scan
    1158, 17 m away, with 0.70).
    """
    c = config
    bound = c.icp_place_ratio * best.inlier_fraction
    return any(
        icp_fit_accepted(res, c, bound)
        and odometry.chi2(slot_query, slot, res.T_target_source) > odometry.gate
        for group in others
        for slot, res in group
    )


def _unique(
    config: LaserBayesConfig,
    targets: IcpTargets,
    query_points: np.ndarray,
    found: list[tuple[int, IcpResult] | None],
    n_mapped: int,
    coarse_stride: int,
) -> list[tuple[int, IcpResult] | None]:
    """``found`` with the ambiguous alignments (``ambiguity.ambiguous_alignments``) set to None;
    unchanged when ``icp_ambiguity_offsets`` is empty."""
    c = config
    kept = [k for k, f in enumerate(found) if f is not None]
    if not c.icp_ambiguity_offsets or not kept:
        return found
    flags = ambiguous_alignments(
        query_points,
        [(targets.around(found[k][0], c.icp_submap_scans, n_mapped), found[k][1]) for k in kept],
        c.icp_ambiguity_offsets,
        c.icp_ambiguity_distance,
        c.icp_ambiguity_ratio,
        c.icp_max_rmse,
        inlier_distance=c.icp_inlier_distance,
        screen=c.icp_screen,
        coarse_stride=coarse_stride,
    )
    out = list(found)
    for k, flag in zip(kept, flags, strict=True):
        if flag:
            out[k] = None
    return out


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

    Each target is aligned onto as its local submap with ``track_submap_scans`` (runs screened by
    ``track_fraction_screen``); an alignment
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
        fraction_screen=c.track_fraction_screen,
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
