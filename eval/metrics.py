"""Trajectory error metrics: ATE, RPE and revisit drift, and their statistics.

Pure numerics on ``frontend.types.Trajectory`` and numpy arrays; nothing is modified in place.
Trajectories given to ``ate``, ``rpe`` and ``revisit_drift`` must already be associated
(``eval.association.associate``); the alignment modes are ``eval.alignment``'s, KITTI drift is
``eval.kitti_drift``.

The conventions are evo's (``evo.core``), so the figures equal ``evo_ape`` / ``evo_rpe``:
relative pose errors ``E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)`` with SE(3) inverses taken as
``[R^T, -R^T t]`` (``eval.alignment.rigid_inverse``); rotation angles through
``scipy.spatial.transform.Rotation``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from loopgraph.eval import alignment
from loopgraph.eval.alignment import rigid_inverse
from loopgraph.eval.association import check_associated
from loopgraph.frontend.geometry import se2_to_se3
from loopgraph.frontend.types import Trajectory

__all__ = [
    "check_frame_pairs",
    "ErrorStats",
    "RPE_RELATIONS",
    "DELTA_UNITS",
    "RevisitDrift",
    "position_errors",
    "ate",
    "ate_rmse",
    "rpe_pairs",
    "rpe_errors",
    "rpe",
    "path_distances",
    "revisit_drift",
]

RPE_RELATIONS = ("translation", "rotation_deg", "rotation_rad")
DELTA_UNITS = ("frames", "m")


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


def position_errors(est: Trajectory, ref: Trajectory, align: str = "se3", n_to_align: int | None = None):
    """Translation error of each pose after alignment, shape (N,) [m] (evo's APE translation part)."""
    moved = alignment.align(est, ref, align, n_to_align)
    return np.linalg.norm(moved.positions - ref.positions, axis=1)


def ate(est: Trajectory, ref: Trajectory, align: str = "se3", n_to_align: int | None = None) -> ErrorStats:
    """Absolute trajectory error: translation error per pose after alignment [m].

    Parameters
    ----------
    est, ref : Trajectory
        Associated trajectories of equal length N >= 1.
    align : str
        Alignment mode, one of ``ALIGN_MODES``.
    n_to_align : int or None
        Fit the alignment on the first poses only (see ``align``).
    """
    return ErrorStats.from_errors(position_errors(est, ref, align, n_to_align))


def ate_rmse(poses: np.ndarray, truth: np.ndarray) -> float:
    """ATE RMSE [m] of a pose stack against the true one, after the best rigid alignment.

    For pose graphs, whose nodes have no stamps: node k of ``poses`` is node k of ``truth``.

    Parameters
    ----------
    poses, truth : ndarray, shape (N, 3, 3) or (N, 4, 4)
        Estimated and true ``T_world_node``; SE(2) is aligned in the plane (``"se2"``), SE(3)
        rigidly (``"se3"``).

    Returns
    -------
    float
        ``ate(...).rmse``; NaN when the estimate holds NaN or inf (a diverged solve).
    """
    poses, truth = np.asarray(poses, dtype=np.float64), np.asarray(truth, dtype=np.float64)
    if poses.shape != truth.shape or poses.ndim != 3 or poses.shape[1:] not in ((3, 3), (4, 4)):
        raise ValueError(f"need two (N, 3, 3) or (N, 4, 4) stacks of one shape: {poses.shape}, {truth.shape}")
    if not np.all(np.isfinite(poses)):
        return float("nan")
    stamps = np.arange(len(poses), dtype=np.float64)
    if poses.shape[1] == 3:
        est, ref = Trajectory(stamps, se2_to_se3(poses)), Trajectory(stamps, se2_to_se3(truth))
        return ate(est, ref, "se2").rmse
    return ate(Trajectory(stamps, poses), Trajectory(stamps, truth), "se3").rmse


def path_distances(traj: Trajectory) -> np.ndarray:
    """Distance travelled from the first pose to each pose, shape (N,) [m]."""
    steps = np.linalg.norm(np.diff(traj.positions, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def _pairs_by_path(positions: np.ndarray, delta: float, tol: float, all_pairs: bool) -> list[tuple[int, int]]:
    """evo's ``filter_pairs_by_path``: pairs about ``delta`` metres of travel apart."""
    if all_pairs:
        dist = np.concatenate([[0.0], np.cumsum(np.linalg.norm(positions[:-1] - positions[1:], axis=1))])
        pairs = []
        for i in range(len(dist) - 1):
            ahead = dist[i + 1 :] - dist[i]
            k = int(np.argmin(np.abs(ahead - delta)))
            if np.abs(ahead[k] - delta) <= tol:
                pairs.append((i, k + i + 1))
        return pairs
    ids, travelled = [0], 0.0
    # Accumulated step by step in Python floats, exactly as evo does, so the same pairs result.
    for i in range(1, len(positions)):
        travelled += float(np.linalg.norm(positions[i, :3] - positions[i - 1, :3]))
        if travelled >= delta:
            ids.append(i)
            travelled = 0.0
    return list(zip(ids, ids[1:], strict=False))


def rpe_pairs(
    traj: Trajectory, delta: float = 1, delta_unit: str = "frames", all_pairs: bool = False,
    rel_delta_tol: float = 0.1,
) -> np.ndarray:
    """Index pairs ``(i, j)`` the relative pose error compares, as evo's ``id_pairs_from_delta``.

    Parameters
    ----------
    traj : Trajectory
        The trajectory whose poses set the spacing (evo: the estimate).
    delta : float
        Spacing: a whole number of frames, or metres of travel.
    delta_unit : str
        ``"frames"`` or ``"m"``.
    all_pairs : bool
        Every pose starts a pair (overlapping); otherwise consecutive, non-overlapping pairs.
    rel_delta_tol : float
        With ``"m"`` and ``all_pairs``, accept pairs within ``delta * rel_delta_tol`` of ``delta``.

    Returns
    -------
    ndarray, shape (K, 2), int
    """
    if delta_unit not in DELTA_UNITS:
        raise ValueError(f"delta_unit must be one of {DELTA_UNITS}, got {delta_unit!r}")
    if not delta > 0:
        raise ValueError(f"delta must be positive, got {delta}")
    n = len(traj)
    if delta_unit == "frames":
        if float(delta) != int(delta):
            raise ValueError(f"delta must be a whole number of frames, got {delta}")
        step = int(delta)
        starts = np.arange(n - step) if all_pairs else np.arange(0, n, step)[:-1]
        pairs = np.stack([starts, starts + step], axis=1) if len(starts) else np.zeros((0, 2), int)
        pairs = pairs[pairs[:, 1] < n]
    else:
        pairs = np.array(_pairs_by_path(traj.positions, float(delta), delta * rel_delta_tol, all_pairs), int)
    if len(pairs) == 0:
        raise ValueError(f"delta = {delta} {delta_unit} leaves no pose pair in {n} poses")
    return pairs.reshape(-1, 2)


def _relative_errors(est: Trajectory, ref: Trajectory, pairs: np.ndarray) -> np.ndarray:
    """Relative pose errors ``E_ij = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)``, shape (K, 4, 4)."""
    i, j = pairs[:, 0], pairs[:, 1]
    Q_rel = rigid_inverse(ref.poses[i]) @ ref.poses[j]
    P_rel = rigid_inverse(est.poses[i]) @ est.poses[j]
    return rigid_inverse(Q_rel) @ P_rel


def _rotation_angles(R: np.ndarray) -> np.ndarray:
    """Rotation angle of each (nearly orthonormal) matrix (K, 3, 3) [rad], as evo's so3_log_angle."""
    return Rotation.from_matrix(R).magnitude()


def rpe_errors(
    est: Trajectory, ref: Trajectory, relation: str = "translation", delta: float = 1,
    delta_unit: str = "frames", all_pairs: bool = False, align: str = "none",
    n_to_align: int | None = None, pairs_from_reference: bool = False, rel_delta_tol: float = 0.1,
) -> tuple[np.ndarray, np.ndarray]:
    """Relative pose error of each compared pair (evo's ``metrics.RPE``).

    Parameters
    ----------
    est, ref : Trajectory
        Associated trajectories of equal length N.
    relation : str
        ``"translation"`` [m], ``"rotation_deg"`` [deg] or ``"rotation_rad"`` [rad].
    delta, delta_unit, all_pairs, rel_delta_tol
        Which pairs are compared (``rpe_pairs``).
    align : str
        Alignment of the estimate first (one of ``ALIGN_MODES``); only the scale of ``sim3`` /
        ``scale`` changes the result, rigid motions cancel out of relative poses.
    n_to_align : int or None
        See ``align``.
    pairs_from_reference : bool
        Space the pairs along the reference instead of the estimate.

    Returns
    -------
    errors : ndarray, shape (K,)
    pairs : ndarray, shape (K, 2), int
    """
    if relation not in RPE_RELATIONS:
        raise ValueError(f"relation must be one of {RPE_RELATIONS}, got {relation!r}")
    moved = alignment.align(est, ref, align, n_to_align)
    pairs = rpe_pairs(ref if pairs_from_reference else moved, delta, delta_unit, all_pairs, rel_delta_tol)
    E = _relative_errors(moved, ref, pairs)
    if relation == "translation":
        return np.linalg.norm(E[:, :3, 3], axis=1), pairs
    angles = _rotation_angles(E[:, :3, :3])
    return (np.rad2deg(angles) if relation == "rotation_deg" else angles), pairs


def rpe(est: Trajectory, ref: Trajectory, relation: str = "translation", **options) -> ErrorStats:
    """Statistics of the relative pose error; keyword options as for ``rpe_errors``."""
    return ErrorStats.from_errors(rpe_errors(est, ref, relation, **options)[0])


def check_frame_pairs(accepted_pairs: np.ndarray, n: int) -> np.ndarray:
    """Frame index pairs as an int64 ``(K, 2)`` array; ``ValueError`` on a bad shape or index."""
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


@dataclass(frozen=True)
class RevisitDrift:
    """Drift accumulated between a first visit and a revisit of the same place.

    Attributes
    ----------
    pairs : ndarray, shape (K, 2), int
        ``(query, match)`` pose indices, the query being the revisit.
    translation : ndarray, shape (K,)
        Translation error of the relative pose ``T_match_query`` [m].
    rotation_deg : ndarray, shape (K,)
        Its rotation error [deg].
    distance : ndarray, shape (K,)
        Distance travelled along the reference between the two visits [m].
    """

    pairs: np.ndarray
    translation: np.ndarray
    rotation_deg: np.ndarray
    distance: np.ndarray


def revisit_drift(est: Trajectory, ref: Trajectory, pairs: np.ndarray) -> RevisitDrift:
    """The relative pose error between each revisit and its first visit.

    Independent of any alignment: it compares ``T_match_query`` of the estimate with that of the
    reference, i.e. how far apart the estimate puts two visits of one place (odometry drifts
    here; a closed loop brings it back to the measurement's accuracy).

    Parameters
    ----------
    est, ref : Trajectory
        Associated trajectories of equal length N.
    pairs : ndarray, shape (K, 2), int
        ``(query, match)`` indices in ``[0, N)``.
    """
    check_associated(est, ref)
    pairs = check_frame_pairs(pairs, len(est))
    if len(pairs) == 0:
        empty = np.zeros(0)
        return RevisitDrift(pairs, empty, empty, empty)
    E = _relative_errors(est, ref, pairs[:, ::-1])  # (match, query): the revisit seen from the visit
    dist = path_distances(ref)
    return RevisitDrift(
        pairs=pairs,
        translation=np.linalg.norm(E[:, :3, 3], axis=1),
        rotation_deg=np.rad2deg(_rotation_angles(E[:, :3, :3])),
        distance=np.abs(dist[pairs[:, 0]] - dist[pairs[:, 1]]),
    )
