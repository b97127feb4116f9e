"""Alignment of an estimated trajectory onto a reference: Umeyama fits and evo's alignment modes.

The conventions are evo's (``evo.core``): Umeyama alignment applied as ``T @ pose`` with the
scale on positions only; SE(3) inverses taken as ``[R^T, -R^T t]`` (``rigid_inverse``), which
matters for the slightly non-orthonormal rotations of KITTI files.
"""

from __future__ import annotations

import numpy as np

from loopgraph.eval.association import check_associated
from loopgraph.frontend.geometry import se3
from loopgraph.frontend.types import Trajectory

__all__ = ["ALIGN_MODES", "umeyama_alignment", "align", "rigid_inverse"]

ALIGN_MODES = ("se3", "sim3", "se2", "origin", "scale", "none")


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


def rigid_inverse(T: np.ndarray) -> np.ndarray:
    """``[R^T, -R^T t]`` of poses (..., 4, 4): the SE(3) inverse evo uses (exact for orthonormal R)."""
    R_t = np.swapaxes(T[..., :3, :3], -1, -2)
    return se3(R_t, -np.einsum("...ij,...j->...i", R_t, T[..., :3, 3]))


def _aligned(est: Trajectory, ref: Trajectory, mode: str, n_to_align: int | None = None) -> Trajectory:
    if mode not in ALIGN_MODES:
        raise ValueError(f"alignment mode must be one of {ALIGN_MODES}, got {mode!r}")
    check_associated(est, ref)
    if mode == "none":
        return est
    if len(est) == 0:
        raise ValueError("cannot align empty trajectories")
    if mode == "origin":
        # evo's align_origin: the first estimated pose is put exactly on the first reference pose.
        T = ref.poses[0] @ rigid_inverse(est.poses[0])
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
