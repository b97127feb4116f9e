"""Trajectory association, alignment, ATE, RPE, KITTI drift, revisit drift and loop quality.

Pure numerics on ``frontend.types.Trajectory`` and numpy arrays; nothing is modified in place.
Trajectories given to ``align``, ``ate``, ``rpe`` and the drift functions must already be
associated (``associate``): pose k of the estimate and pose k of the reference belong to the
same instant.

The conventions are evo's (``evo.core``), so the figures equal ``evo_ape`` / ``evo_rpe``:
association by nearest stamp within ``max_diff`` starting from the shorter trajectory; Umeyama
alignment applied as ``T @ pose`` with the scale on positions only; relative pose errors
``E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j)`` with SE(3) inverses taken as ``[R^T, -R^T t]`` (as evo
does, which matters for the slightly non-orthonormal rotations of KITTI files); rotation angles
through ``scipy.spatial.transform.Rotation``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from loopgraph.frontend.geometry import se2_to_se3, se3
from loopgraph.frontend.types import Trajectory

__all__ = [
    "check_frame_pairs",
    "ALIGN_MODES",
    "ErrorStats",
    "RPE_RELATIONS",
    "DELTA_UNITS",
    "KITTI_LENGTHS",
    "RevisitDrift",
    "umeyama_alignment",
    "associate",
    "align",
    "position_errors",
    "ate",
    "ate_rmse",
    "rpe_pairs",
    "rpe_errors",
    "rpe",
    "path_distances",
    "kitti_drift",
    "revisit_drift",
]

ALIGN_MODES = ("se3", "sim3", "se2", "origin", "scale", "none")
RPE_RELATIONS = ("translation", "rotation_deg", "rotation_rad")
DELTA_UNITS = ("frames", "m")
KITTI_LENGTHS = (100.0, 200.0, 300.0, 400.0, 500.0, 600.0, 700.0, 800.0)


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


def _rigid_inverse(T: np.ndarray) -> np.ndarray:
    """``[R^T, -R^T t]`` of poses (..., 4, 4): the SE(3) inverse evo uses (exact for orthonormal R)."""
    R_t = np.swapaxes(T[..., :3, :3], -1, -2)
    return se3(R_t, -np.einsum("...ij,...j->...i", R_t, T[..., :3, 3]))


def _check_associated(est: Trajectory, ref: Trajectory) -> None:
    if len(est) != len(ref):
        raise ValueError(f"trajectories must be associated (same length), got {len(est)} and {len(ref)}")


def _aligned(est: Trajectory, ref: Trajectory, mode: str, n_to_align: int | None = None) -> Trajectory:
    if mode not in ALIGN_MODES:
        raise ValueError(f"alignment mode must be one of {ALIGN_MODES}, got {mode!r}")
    _check_associated(est, ref)
    if mode == "none":
        return est
    if len(est) == 0:
        raise ValueError("cannot align empty trajectories")
    if mode == "origin":
        # evo's align_origin: the first estimated pose is put exactly on the first reference pose.
        T = ref.poses[0] @ _rigid_inverse(est.poses[0])
        return Trajectory(est.stamps, T @ est.poses)
    n = len(est) if n_to_align is None else int(n_to_align)
    if not 1 <= n <= len(est):
        raise ValueError(f"n_to_align must be in [1, {len(est)}], got {n_to_align}")
    src, dst = est.positions[:n], ref.positions[:n]
    if mode == "se2":
        R2, t2, s = umeyama_alignment(src[:, :2], dst[:, :2])
        R, t = _yaw_rotation(R2), np.array([t2[0], t2[1], 0.0])
    else:
        R, t, s = umeyama_alignment(src, dst, with_scale=mode in ("sim3", "scale"))
    if mode == "scale":
        # evo's correct_only_scale: the Sim(3) scale applied alone, no rotation or translation.
        poses = est.poses.copy()
        poses[:, :3, 3] *= s
        return Trajectory(est.stamps, poses)
    # The scale acts on positions only; orientations are rotated, never scaled.
    poses = se3(R @ est.poses[:, :3, :3], s * est.positions @ R.T + t)
    return Trajectory(est.stamps, poses)


def align(est: Trajectory, ref: Trajectory, mode: str, n_to_align: int | None = None) -> Trajectory:
    """The estimate moved onto the reference by the best transform of one kind.

    Parameters
    ----------
    est, ref : Trajectory
        Associated trajectories of equal length N.
    mode : str
        ``"se3"`` rigid motion; ``"sim3"`` rigid motion and scale; ``"se2"`` planar motion
        (x, y and yaw about z only; z and the tilt are left alone); ``"origin"`` the rigid
        motion putting the first estimated pose on the first reference pose; ``"scale"`` the
        Sim(3) scale alone; ``"none"`` returns ``est``.
    n_to_align : int or None
        Fit the Umeyama modes on the first ``n_to_align`` poses only (evo's ``n_to_align``);
        all poses when None. The transform is applied to the whole trajectory.

    Returns
    -------
    Trajectory
        A new trajectory with the stamps of ``est``.
    """
    return _aligned(est, ref, mode, n_to_align)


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
    moved = _aligned(est, ref, align, n_to_align)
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
    Q_rel = _rigid_inverse(ref.poses[i]) @ ref.poses[j]
    P_rel = _rigid_inverse(est.poses[i]) @ est.poses[j]
    return _rigid_inverse(Q_rel) @ P_rel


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
    moved = _aligned(est, ref, align, n_to_align)
    pairs = rpe_pairs(ref if pairs_from_reference else moved, delta, delta_unit, all_pairs, rel_delta_tol)
    E = _relative_errors(moved, ref, pairs)
    if relation == "translation":
        return np.linalg.norm(E[:, :3, 3], axis=1), pairs
    angles = _rotation_angles(E[:, :3, :3])
    return (np.rad2deg(angles) if relation == "rotation_deg" else angles), pairs


def rpe(est: Trajectory, ref: Trajectory, relation: str = "translation", **options) -> ErrorStats:
    """Statistics of the relative pose error; keyword options as for ``rpe_errors``."""
    return ErrorStats.from_errors(rpe_errors(est, ref, relation, **options)[0])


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
    _check_associated(est, ref)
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
    _check_associated(est, ref)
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
