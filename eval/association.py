"""Association of two trajectories by time stamp, as ``evo.core.sync.associate_trajectories``.

Every metric of ``eval.metrics``, ``eval.alignment`` and ``eval.kitti_drift`` takes associated
trajectories: pose k of the estimate and pose k of the reference belong to the same instant.
"""

from __future__ import annotations

import numpy as np

from loopgraph.frontend.types import Trajectory

__all__ = ["associate", "check_associated"]


def check_associated(est: Trajectory, ref: Trajectory) -> None:
    """``ValueError`` unless the two trajectories have one length (as ``associate`` leaves them)."""
    if len(est) != len(ref):
        raise ValueError(f"trajectories must be associated (same length), got {len(est)} and {len(ref)}")


def _matching_indices(short: np.ndarray, long: np.ndarray, max_diff: float) -> tuple[np.ndarray, np.ndarray]:
    """evo's ``matching_time_indices`` for sorted stamps: nearest stamp of ``long`` per ``short``."""
    keep = (short >= long[0] - max_diff) & (short <= long[-1] + max_diff)
    idx_short = np.nonzero(keep)[0]
    upper = np.minimum(np.searchsorted(long, short[idx_short], side="right"), len(long) - 1)
    diff_ub = long[upper] - short[idx_short]
    diff_lb = np.where(upper > 0, short[idx_short] - long[np.maximum(upper - 1, 0)], np.inf)
    take_ub = (diff_ub <= max_diff) & (diff_ub < diff_lb)
    take_lb = ~take_ub & (diff_lb <= max_diff) & (diff_lb <= diff_ub)
    ok = take_ub | take_lb
    return idx_short[ok], np.where(take_ub, upper, upper - 1)[ok]


def associate(
    est: Trajectory, ref: Trajectory, max_diff: float = 0.01, offset: float = 0.0
) -> tuple[Trajectory, Trajectory]:
    """Pair the poses of two trajectories by time stamp, as ``evo.core.sync.associate_trajectories``.

    Every pose of the shorter trajectory is paired with the pose of the longer one nearest in
    time, if that is at most ``max_diff`` away; unpaired poses are dropped (a pose of the longer
    trajectory may be paired twice, as in evo).

    Parameters
    ----------
    est, ref : Trajectory
        Estimate and reference, stamps in seconds.
    max_diff : float
        Largest accepted time difference [s], >= 0.
    offset : float
        Added to the estimate's stamps for the matching only [s] (evo's ``offset_2``).

    Returns
    -------
    (Trajectory, Trajectory)
        The associated estimate and reference, of equal length, each keeping its own stamps.

    Raises
    ------
    ValueError
        When no pose can be paired.
    """
    if not (np.isfinite(max_diff) and max_diff >= 0):
        raise ValueError(f"max_diff must be a non-negative number, got {max_diff}")
    if len(est) == 0 or len(ref) == 0:
        raise ValueError("cannot associate an empty trajectory")
    est_longer = len(est) > len(ref)  # evo starts from the trajectory with fewer poses
    if est_longer:
        i_ref, i_est = _matching_indices(ref.stamps, est.stamps + offset, max_diff)
    else:
        i_est, i_ref = _matching_indices(est.stamps, ref.stamps - offset, max_diff)
    if len(i_est) == 0:
        raise ValueError(
            f"no matching time stamps between estimate and reference with max_diff {max_diff} s "
            f"and offset {offset} s"
        )
    return _subset(est, i_est), _subset(ref, i_ref)


def _subset(traj: Trajectory, ids: np.ndarray) -> Trajectory:
    """Poses ``ids`` of ``traj``; a repeated pose gets its stamp nudged to stay increasing."""
    stamps = traj.stamps[ids]
    repeated = np.diff(stamps) <= 0
    if np.any(repeated):
        # The same long-trajectory pose matched twice: only its stamp needs to move (by 1 ulp
        # per repeat); the stamps of associated pairs are never used for the metrics.
        stamps = stamps.copy()
        for k in np.nonzero(repeated)[0] + 1:
            stamps[k] = np.nextafter(stamps[k - 1], np.inf)
    return Trajectory(stamps, traj.poses[ids])
