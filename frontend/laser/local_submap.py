"""Local submaps of method ``laser-bayes``: a few mapped scans merged into one ICP target (issue 20).

A single 180 deg scan seen from 2-3 m away, or round a corner, shares too few points with the
query for the inlier fraction an accepted loop needs, although the scans driven just before
and after it see the rest of the place. Merged into the frame of the match scan with the
odometry between them (accurate over a few scans, unlike the odometry across a loop), they
make one target that covers what the query sees; the alignment is still ``T_match_query``, a
constraint between the query and the match scan. Not in Chen & Wang (their metric check is by
hand); the project's earlier node-map test merged a whole node (10 m) and blurred it
(``frontend.methods.laser_bayes``, deviations), so only ``scans`` either side are merged.
From the reference pose the submap of 2 scans either side passed the fitness bounds with a
correct pose for 27 of the 44 ACES revisiting scans that had no kept loop, the scan alone for 9
(``scripts/diagnose_laser_recall.py``, seed 0).

Two checks came with it (``LaserBayesConfig.track_span_from_anchor``, ``track_max_shift``): with
the tracking reaching 30 scans, its target span (4 scans per scan of the window around the
anchor's match) took scans of another pass that the odometry between them placed near the
prediction with a pose off by that odometry's drift, and chains of tracked loops slid along
corridors (Intel, seed 0: 7 wrong-pose loops kept by the back end). Searching 4 scans per scan
since the anchor (at least 40, the reach of the earlier 10-scan window) and rejecting a tracked
alignment that ends farther than 0.5 m from its prediction (the anchor and the odometry of a
few scans, far more precise than the odometry across a loop) kept none there
(``docs/benchmarks/laser_bayes.md``, fourth session).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from loopgraph.frontend.geometry import relative
from loopgraph.frontend.scan_geometry import IcpTarget, icp_target, scan_points

__all__ = ["IcpTargets", "merge_scans", "submap_slots"]


def submap_slots(
    centre: int, scans: int, n_mapped: int, poses: Sequence[np.ndarray | None]
) -> tuple[int, ...]:
    """The slots of the local submap around ``centre``: ``scans`` either side, mapped, with odometry.

    Parameters
    ----------
    centre : int
        Slot of the match scan (in the result, whatever ``n_mapped`` says).
    scans : int
        Scans taken on each side of ``centre``; 0 gives the match scan alone.
    n_mapped : int
        Slots below this are mapped (older than the exclusion window).
    poses : sequence of (3, 3) ndarray or None
        Odometry pose of every stored slot.

    Returns
    -------
    tuple of int
        Sorted slots, ``centre`` among them; only ``centre`` when it has no odometry.
    """
    if poses[centre] is None:
        return (centre,)
    lo, hi = max(0, centre - scans), min(n_mapped, centre + scans + 1)
    return tuple(sorted({centre, *(k for k in range(lo, hi) if poses[k] is not None)}))


def merge_scans(
    slots: Sequence[int],
    centre: int,
    points_of: Callable[[int], np.ndarray],
    poses: Sequence[np.ndarray | None],
) -> np.ndarray:
    """End points of ``slots`` in the frame of ``centre``, placed by the odometry between them.

    Parameters
    ----------
    slots : sequence of int
        Slots to merge (``submap_slots``); every one has an odometry pose.
    centre : int
        The slot whose frame the result is in.
    points_of : callable
        ``points_of(slot)`` gives that scan's end points, (N, 2) [m], in its own frame.
    poses : sequence of (3, 3) ndarray
        Odometry pose ``T_odom_body`` of every slot.

    Returns
    -------
    ndarray, shape (M, 2)
        The merged points [m], ``centre``'s own first.
    """
    order = [centre, *(k for k in slots if k != centre)]
    merged = []
    for k in order:
        pts = np.asarray(points_of(k), dtype=np.float64).reshape(-1, 2)
        if k != centre:
            T = relative(poses[centre], poses[k])
            pts = pts @ T[:2, :2].T + T[:2, 2]
        merged.append(pts)
    return np.concatenate(merged, axis=0)


@dataclass
class IcpTargets:
    """ICP targets of the method's stored scans, cached (the same targets are tried again and again).

    Attributes
    ----------
    scans : list of LaserScan
        The stored scans, by slot (the method's own list: it grows as scans arrive).
    poses : list of (3, 3) ndarray or None
        Their odometry poses, by slot (likewise shared).
    submap_limit : int
        Local submaps kept; the oldest is dropped beyond it (single scans are all kept).
    """

    scans: list
    poses: list
    submap_limit: int = 256
    _single: dict = field(default_factory=dict, repr=False)
    _merged: dict = field(default_factory=dict, repr=False)

    def scan(self, slot: int) -> IcpTarget:
        """The target of one stored scan."""
        if slot not in self._single:
            self._single[slot] = icp_target(scan_points(self.scans[slot]))
        return self._single[slot]

    def around(self, slot: int, scans: int, n_mapped: int) -> IcpTarget:
        """The local submap of ``slot`` (``submap_slots``, in its frame); the scan alone for 0."""
        slots = submap_slots(slot, scans, n_mapped, self.poses) if scans else (slot,)
        if len(slots) == 1:
            return self.scan(slot)
        if slots not in self._merged:
            if len(self._merged) >= self.submap_limit:
                del self._merged[next(iter(self._merged))]  # the oldest
            self._merged[slots] = icp_target(merge_scans(slots, slot, lambda k: self.scan(k)[0], self.poses))
        return self._merged[slots]
