"""Trajectory alignment, absolute trajectory error and loop-detection quality.

Pure numerics on ``frontend.types.Trajectory`` and numpy arrays; nothing is modified in place.
Trajectories given to ``align`` and ``ate`` must already be associated: pose k of the estimate
and pose k of the reference belong to the same instant.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from frontend.geometry import se3
from frontend.types import Trajectory

__all__ = [
    "ALIGN_MODES",
    "ErrorStats",
    "umeyama_alignment",
    "align",
    "ate",
    "loop_precision_recall",
]

ALIGN_MODES = ("se3", "sim3", "se2", "none")


def umeyama_alignment(
    src: np.ndarray, dst: np.ndarray, with_scale: bool = False
) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares similarity taking ``src`` points onto ``dst`` points (Umeyama 1991).

    Minimises ``sum_k || dst_k - (s R src_k + t) ||^2`` over rotations ``R`` (det +1, the
    reflection case is corrected as in Umeyama's eq. 39), translations ``t`` and, when
    ``with_scale``, the scale ``s > 0``.

    Parameters
    ----------
    src, dst : ndarray, shape (N, d)
        Corresponding points, N >= 1.
    with_scale : bool
        Estimate the scale; otherwise ``s = 1``.

    Returns
    -------
    R : ndarray, shape (d, d)
    t : ndarray, shape (d,)
    s : float
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    if src.ndim != 2 or src.shape != dst.shape or len(src) == 0:
        raise ValueError(
            f"umeyama needs two non-empty (N, d) arrays of one shape, got {src.shape}, {dst.shape}"
        )
    n, d = src.shape
    mu_src, mu_dst = src.mean(0), dst.mean(0)
    src_c, dst_c = src - mu_src, dst - mu_dst
    cov = dst_c.T @ src_c / n
    U, D, Vt = np.linalg.svd(cov)
    S = np.eye(d)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[-1, -1] = -1.0  # the best orthogonal matrix is a reflection: flip the weakest axis
    R = U @ S @ Vt
    if with_scale:
        var_src = np.mean(np.sum(src_c**2, axis=1))
        if var_src == 0.0:
            raise ValueError("umeyama cannot estimate a scale from coincident source points")
        s = float(np.sum(D * np.diag(S)) / var_src)
    else:
        s = 1.0
    t = mu_dst - s * R @ mu_src
    return R, t, s


def _yaw_rotation(R2: np.ndarray) -> np.ndarray:
    """The 3-D rotation about z with the same angle as the 2-D rotation ``R2`` (2, 2)."""
    R = np.eye(3)
    R[:2, :2] = R2
    return R


def _aligned(est: Trajectory, ref: Trajectory, mode: str) -> Trajectory:
    if mode not in ALIGN_MODES:
        raise ValueError(f"alignment mode must be one of {ALIGN_MODES}, got {mode!r}")
    if len(est) != len(ref):
        raise ValueError(f"trajectories must be associated (same length), got {len(est)} and {len(ref)}")
    if mode == "none":
        return est
    if len(est) == 0:
        raise ValueError("cannot align empty trajectories")
    if mode == "se2":
        R2, t2, s = umeyama_alignment(est.positions[:, :2], ref.positions[:, :2])
        R, t = _yaw_rotation(R2), np.array([t2[0], t2[1], 0.0])
    else:
        R, t, s = umeyama_alignment(est.positions, ref.positions, with_scale=mode == "sim3")
    # The scale acts on positions only; orientations are rotated, never scaled.
    poses = se3(R @ est.poses[:, :3, :3], s * est.positions @ R.T + t)
    return Trajectory(est.stamps, poses)


def align(est: Trajectory, ref: Trajectory, mode: str) -> Trajectory:
    """The estimate moved onto the reference by the best transform of one kind.

    Parameters
    ----------
    est, ref : Trajectory
        Associated trajectories of equal length N.
    mode : str
        ``"se3"`` rigid motion; ``"sim3"`` rigid motion and scale; ``"se2"`` planar motion
        (x, y and yaw about z only; z and the tilt are left alone); ``"none"`` returns ``est``.

    Returns
    -------
    Trajectory
        A new trajectory with the stamps of ``est``.
    """
    return _aligned(est, ref, mode)


@dataclass(frozen=True)
class ErrorStats:
    """Summary of per-pose errors (units of the errors, usually metres).

    ``std`` is the population standard deviation (``ddof=0``), as evo reports it.
    """

    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float

    @classmethod
    def from_errors(cls, errors: np.ndarray) -> ErrorStats:
        """Statistics of a non-empty, finite 1-D array of errors, shape (N,)."""
        e = np.asarray(errors, dtype=np.float64)
        if e.ndim != 1 or len(e) == 0:
            raise ValueError(f"errors must be a non-empty 1-D array, got shape {e.shape}")
        if not np.all(np.isfinite(e)):
            raise ValueError("errors contain NaN or inf")
        return cls(
            rmse=float(np.sqrt(np.mean(e**2))),
            mean=float(np.mean(e)),
            median=float(np.median(e)),
            std=float(np.std(e)),
            min=float(np.min(e)),
            max=float(np.max(e)),
        )

    def as_dict(self) -> dict[str, float]:
        """The fields as a plain dict (for JSON reports)."""
        return asdict(self)


def ate(est: Trajectory, ref: Trajectory, align: str = "se3") -> ErrorStats:
    """Absolute trajectory error: translation error per pose after alignment [m].

    Parameters
    ----------
    est, ref : Trajectory
        Associated trajectories of equal length N >= 1.
    align : str
        Alignment mode, one of ``ALIGN_MODES``.
    """
    moved = _aligned(est, ref, align)
    return ErrorStats.from_errors(np.linalg.norm(moved.positions - ref.positions, axis=1))


def _check_pairs(accepted_pairs: np.ndarray, n: int) -> np.ndarray:
    pairs = np.asarray(accepted_pairs)
    if pairs.shape in ((0,), (0, 2)):  # an empty list has no second axis
        return np.zeros((0, 2), dtype=np.int64)
    if pairs.ndim != 2 or pairs.shape[1] != 2:
        raise ValueError(f"accepted pairs must be (K, 2), got {pairs.shape}")
    if not np.issubdtype(pairs.dtype, np.integer):
        raise ValueError(f"accepted pairs must be integer frame indices, got dtype {pairs.dtype}")
    if pairs.min() < 0 or pairs.max() >= n:
        raise ValueError(f"accepted pair index outside [0, {n})")
    return pairs.astype(np.int64)


def loop_precision_recall(accepted_pairs: np.ndarray, truth: np.ndarray, tolerance: int = 0) -> dict:
    """Precision and recall of accepted loop closures against a ground-truth loop matrix.

    A pair ``(q, m)`` is true when ``truth[q, m']`` holds for some ``|m' - m| <= tolerance``.
    Precision is the fraction of accepted pairs that are true (duplicates count each time);
    with no accepted pair it is 1.0 (vacuously: no false alarm was raised). Recall is the
    fraction of query rows having at least one loop in ``truth`` for which at least one true
    pair was accepted; with no such row it is 1.0 (nothing to find). The counts are returned
    too, so the vacuous cases can be told apart.

    Parameters
    ----------
    accepted_pairs : ndarray, shape (K, 2), int
        ``(query, match)`` frame indices of the accepted loops.
    truth : ndarray, shape (N, N), bool
        ``truth[q, m]`` is True when frame q revisits the place of frame m.
    tolerance : int
        How many frames the match may be off, >= 0.

    Returns
    -------
    dict
        ``precision``, ``recall`` (float), ``true_positives``, ``false_positives``,
        ``queries_with_loops``, ``queries_detected`` (int).
    """
    truth = np.asarray(truth)
    if truth.ndim != 2 or truth.shape[0] != truth.shape[1]:
        raise ValueError(f"truth must be a square (N, N) matrix, got {truth.shape}")
    if truth.dtype != bool:
        raise ValueError(f"truth must be boolean, got dtype {truth.dtype}")
    if int(tolerance) != tolerance or tolerance < 0:
        raise ValueError(f"tolerance must be a non-negative integer, got {tolerance}")
    n = truth.shape[0]
    pairs = _check_pairs(accepted_pairs, n)
    tolerance = int(tolerance)
    # Widen every true loop by the tolerance along the match axis: one cumulative-sum pass.
    padded = np.concatenate([np.zeros((n, 1), np.int64), np.cumsum(truth, axis=1)], axis=1)
    hi = np.minimum(np.arange(n) + tolerance + 1, n)
    lo = np.maximum(np.arange(n) - tolerance, 0)
    near = (padded[:, hi] - padded[:, lo]) > 0
    correct = near[pairs[:, 0], pairs[:, 1]]
    tp = int(correct.sum())
    fp = len(pairs) - tp
    has_loop = truth.any(axis=1)
    detected = np.zeros(n, dtype=bool)
    detected[pairs[correct, 0]] = True
    n_loops = int(has_loop.sum())
    n_detected = int((detected & has_loop).sum())
    return {
        "precision": tp / len(pairs) if len(pairs) else 1.0,
        "recall": n_detected / n_loops if n_loops else 1.0,
        "true_positives": tp,
        "false_positives": fp,
        "queries_with_loops": n_loops,
        "queries_detected": n_detected,
    }
