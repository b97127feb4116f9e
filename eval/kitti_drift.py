"""KITTI odometry drift: relative errors over segments of fixed travelled length (the devkit's)."""

from __future__ import annotations

import numpy as np

from loopgraph.eval.association import check_associated
from loopgraph.eval.metrics import path_distances
from loopgraph.frontend.types import Trajectory

__all__ = ["KITTI_LENGTHS", "kitti_drift"]

KITTI_LENGTHS = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)


def _kitti_rotation_error(E: np.ndarray) -> np.ndarray:
    """The KITTI devkit's rotation error: ``acos((trace - 1) / 2)`` clipped, shape (K,) [rad]."""
    d = 0.5 * (np.trace(E[:, :3, :3], axis1=1, axis2=2) - 1.0)
    return np.arccos(np.clip(d, -1.0, 1.0))


def kitti_drift(
    est: Trajectory, ref: Trajectory, lengths: tuple[float, ...] = KITTI_LENGTHS, step: int = 10
) -> dict:
    """KITTI odometry drift: relative errors over segments of fixed travelled length.

    As the KITTI devkit (``evaluate_odometry.cpp``): every ``step``-th reference frame starts a
    segment of each length; it ends at the first frame whose travelled distance (along the
    reference) exceeds the start's by more than the length. The error of a segment is
    ``(P_first^-1 P_last)^-1 (Q_first^-1 Q_last)``; its translation norm and rotation angle are
    divided by the segment length and averaged over all segments.

    Parameters
    ----------
    est, ref : Trajectory
        Associated trajectories of equal length N.
    lengths : tuple of float
        Segment lengths [m], default 100, 200, ..., 800.
    step : int
        Frame step between segment starts (the devkit uses 10).

    Returns
    -------
    dict
        ``t_err_percent`` (mean translation drift, %), ``r_err_deg_per_100m`` (mean rotation
        drift, deg / 100 m), ``segments`` (count), ``per_length``: {length: {t_err_percent,
        r_err_deg_per_100m, segments}} for the lengths with at least one segment. Both means are
        NaN when the run is shorter than the shortest length.
    """
    check_associated(est, ref)
    if step < 1:
        raise ValueError(f"step must be >= 1, got {step}")
    dist = path_distances(ref)
    starts = np.arange(0, len(ref), int(step))
    t_all, r_all, per_length = [], [], {}
    for length in lengths:
        # First frame strictly farther than the segment length (devkit: dist[i] > dist[first] + len).
        ends = np.searchsorted(dist, dist[starts] + length, side="right")
        ok = ends < len(ref)
        first, last = starts[ok], ends[ok]
        if len(first) == 0:
            continue
        delta_ref = np.linalg.inv(ref.poses[first]) @ ref.poses[last]
        delta_est = np.linalg.inv(est.poses[first]) @ est.poses[last]
        E = np.linalg.inv(delta_est) @ delta_ref
        t_err = np.linalg.norm(E[:, :3, 3], axis=1) / length
        r_err = _kitti_rotation_error(E) / length
        t_all.append(t_err)
        r_all.append(r_err)
        per_length[float(length)] = {
            "t_err_percent": float(100.0 * t_err.mean()),
            "r_err_deg_per_100m": float(np.rad2deg(r_err.mean()) * 100.0),
            "segments": len(first),
        }
    t = np.concatenate(t_all) if t_all else np.zeros(0)
    r = np.concatenate(r_all) if r_all else np.zeros(0)
    return {
        "t_err_percent": float(100.0 * t.mean()) if len(t) else float("nan"),
        "r_err_deg_per_100m": float(np.rad2deg(r.mean()) * 100.0) if len(r) else float("nan"),
        "segments": len(t),
        "per_length": per_length,
    }
