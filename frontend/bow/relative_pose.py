"""Metric planar relative pose of a loop from bearings: triangulate a place, locate the query in it.

The epipolar geometry of two views gives the direction of their baseline, not its length. A
place ``p`` and a neighbour ``p + k`` of the same pass have a metric baseline from odometry
(short, so its drift is negligible): the features matched between them triangulate to 3-D points
in ``p``'s body frame (``triangulate``, ``place_points``), and the query's bearings of the same
features give its planar pose in that frame (``locate``): RANSAC over a 2-point linear solver,
then Gauss-Newton on the bearing residuals, with the covariance of the fit.

Conventions: body frames x forward, y left, z up (``frontend.bow.bearings``); the camera is at the
body origin and at the same height in every frame (a planar robot), so a planar pose
``(x, y, theta)`` maps to the 3-D rotation about z by ``theta`` and the translation ``(x, y, 0)``.
Poses are ``T_a_b``: frame ``b`` in frame ``a``, SE(2) matrices (``frontend.geometry``).

Linear solver: with ``R^T = [[c, s], [-s, c]]`` the point ``X`` (place frame) is
``X_q = (c X_x + s X_y + u_x, -s X_x + c X_y + u_y, X_z)`` in the query frame (``u = -R^T t``), and
``b x X_q = 0`` for its bearing ``b`` is linear in ``(c, s, u_x, u_y, 1)``: two independent rows per
point, so two points fix the pose. It is solved on the circle ``c^2 + s^2 = 1`` (``_solve``), which
stays exact when every point is at camera height (the constant column vanishes; the scale then
comes from the points' horizontal layout alone).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from loopgraph.frontend.geometry import se2, se2_params

__all__ = ["PlanarPose", "triangulate", "place_points", "linear_pose", "refine_pose", "locate"]


@dataclass(frozen=True)
class PlanarPose:
    """The query's pose in the place's frame, from the bearings of triangulated points.

    Attributes
    ----------
    T_place_query : ndarray, shape (3, 3)
        SE(2) pose of the query body in the place body [m, rad].
    covariance : ndarray, shape (3, 3)
        Covariance of ``(x, y, theta)`` of the fit [m^2, m rad, rad^2] (tangent at the estimate).
    inliers : ndarray, shape (K,), bool
        The correspondences the pose explains within the RANSAC threshold.
    rms_deg : float
        RMS bearing error of the inliers [deg].
    """

    T_place_query: np.ndarray
    covariance: np.ndarray
    inliers: np.ndarray
    rms_deg: float


def _rotation(theta) -> np.ndarray:
    """Rotations about z, shape (..., 3, 3)."""
    c, s = np.cos(theta), np.sin(theta)
    R = np.zeros(np.shape(theta) + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def triangulate(
    b0: np.ndarray, b1: np.ndarray, T_0_1: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Midpoint triangulation of matched bearings of two views of a planar robot.

    Parameters
    ----------
    b0, b1 : ndarray, shape (K, 3)
        Unit bearings of the same features in view 0 and view 1 (each in its body frame).
    T_0_1 : ndarray, shape (3, 3)
        SE(2) pose of view 1 in view 0 [m, rad].

    Returns
    -------
    points : ndarray, shape (K, 3)
        Points in view 0's frame [m] (NaN where the rays do not meet in front of both views).
    parallax : ndarray, shape (K,)
        Angle between the two rays [rad].
    error : ndarray, shape (K,)
        Largest angle between a view's bearing and the direction to the point [rad].
    """
    b0 = np.asarray(b0, dtype=np.float64).reshape(-1, 3)
    x, y, theta = se2_params(T_0_1)
    t = np.array([x, y, 0.0])
    r1 = np.asarray(b1, dtype=np.float64).reshape(-1, 3) @ _rotation(theta).T  # view 1's rays in view 0
    # closest points of the rays l0 b0 and t + l1 r1 (unit rays): the normal equations
    # [1, -d; d, -1] (l0, l1) = (b0 . t, r1 . t) with d = b0 . r1
    d = np.sum(b0 * r1, axis=1)
    e, f = b0 @ t, r1 @ t
    det = d * d - 1.0  # unit rays: b0 . b0 = r1 . r1 = 1
    with np.errstate(divide="ignore", invalid="ignore"):
        l0 = (d * f - e) / det
        l1 = (f - d * e) / det
    points = 0.5 * (l0[:, None] * b0 + t + l1[:, None] * r1)
    parallax = np.arccos(np.clip(d, -1.0, 1.0))
    ok = (l0 > 0) & (l1 > 0) & np.isfinite(l0) & np.isfinite(l1)
    points[~ok] = np.nan
    with np.errstate(invalid="ignore"):
        v0 = points / np.linalg.norm(points, axis=1, keepdims=True)
        v1 = points - t
        v1 /= np.linalg.norm(v1, axis=1, keepdims=True)
        error = np.maximum(
            np.arccos(np.clip(np.sum(v0 * b0, 1), -1, 1)), np.arccos(np.clip(np.sum(v1 * r1, 1), -1, 1))
        )
    error[~ok] = np.inf
    return points, parallax, error


def place_points(
    count: int, views: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]],
    min_parallax_deg: float, max_error_deg: float,
) -> np.ndarray:  # fmt: skip
    """3-D points of a place's features triangulated against neighbouring views, shape (count, 3).

    Each feature takes the view of largest parallax among those where it triangulates within
    ``max_error_deg`` with at least ``min_parallax_deg`` of parallax; the others are NaN.

    Parameters
    ----------
    count : int
        Features of the place.
    views : list of (rows, b_place, b_view, T_place_view)
        Per neighbouring view: the place's feature rows (M,) matched in it, their bearings in the
        place (M, 3) and in the view (M, 3), and the view's SE(2) pose in the place [m, rad].
    min_parallax_deg, max_error_deg : float
        Least ray angle and largest bearing error of a kept point [deg].
    """
    points = np.full((count, 3), np.nan)
    best = np.zeros(count)
    for rows, b_place, b_view, T in views:
        p, parallax, error = triangulate(b_place, b_view, T)
        keep = (parallax >= np.radians(min_parallax_deg)) & (error <= np.radians(max_error_deg))
        keep &= parallax > best[rows]
        points[rows[keep]] = p[keep]
        best[rows[keep]] = parallax[keep]
    return points


def _rows(points: np.ndarray, bearings: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The linear system ``A (c, s, u_x, u_y, 1) = 0`` of ``b x X_q = 0``, shapes (..., 3K, 5)."""
    X, Y, Z = points[..., 0], points[..., 1], points[..., 2]
    bx, by, bz = bearings[..., 0], bearings[..., 1], bearings[..., 2]
    zero = np.zeros_like(X)
    cross_x = np.stack([-bz * Y, bz * X, zero, -bz, by * Z], -1)
    cross_y = np.stack([bz * X, bz * Y, bz, zero, -bx * Z], -1)
    cross_z = np.stack([bx * Y - by * X, -bx * X - by * Y, -by, bx, zero], -1)
    rows = np.stack([cross_x, cross_y, cross_z], -2)  # (..., K, 3, 5)
    return rows.reshape(*rows.shape[:-3], -1, 5)


def _solve(points: np.ndarray, bearings: np.ndarray) -> np.ndarray:
    """Least-squares ``(x, y, theta)`` (..., 3) of the linear system of points (..., K, 3), bearings.

    ``u`` is eliminated (it enters linearly), leaving ``w^T Q w + 2 q^T w`` to minimise on the
    circle ``w = (cos theta, sin theta)``: a trigonometric polynomial of degree 2, so a 1 deg grid
    brackets its global minimum and Newton steps polish it. Of ``theta`` and ``theta + pi`` (the
    same residual when every point is at camera height) the one with more points in front wins.
    """
    rows = _rows(points, bearings)
    A_w, A_u, a = rows[..., :2], rows[..., 2:4], rows[..., 4:]
    normal_u = np.swapaxes(A_u, -1, -2) @ A_u
    eliminate = A_u @ np.linalg.solve(normal_u, np.swapaxes(A_u, -1, -2))  # (..., R, R) projection on A_u
    M, m = A_w - eliminate @ A_w, a - eliminate @ a
    Q = np.swapaxes(M, -1, -2) @ M  # (..., 2, 2)
    q = (np.swapaxes(M, -1, -2) @ m)[..., 0]  # (..., 2)
    grid = np.radians(np.arange(360.0))
    w = np.stack([np.cos(grid), np.sin(grid)], -1)  # (G, 2)
    f = np.einsum("gi,...ij,gj->...g", w, Q, w) + 2.0 * np.einsum("...i,gi->...g", q, w)
    theta = grid[np.argmin(f, axis=-1)]
    for _ in range(6):  # f' = 2 w'.(Q w + q), f'' = 2 (w'.Q w' - w.(Q w + q)), w' = (-sin, cos)
        w, dw = np.stack([np.cos(theta), np.sin(theta)], -1), np.stack([-np.sin(theta), np.cos(theta)], -1)
        g = np.einsum("...ij,...j->...i", Q, w) + q
        d1 = np.sum(dw * g, -1)
        d2 = np.einsum("...i,...ij,...j->...", dw, Q, dw) - np.sum(w * g, -1)
        theta = theta - np.where(d2 > 0, d1 / np.where(d2 > 0, d2, 1.0), 0.0)
    poses = []
    for t in (theta, theta + np.pi):
        w = np.stack([np.cos(t), np.sin(t)], -1)
        u = -np.linalg.solve(normal_u, np.swapaxes(A_u, -1, -2) @ (A_w @ w[..., None] + a))[..., 0]
        poses.append(_params(np.concatenate([w, u], -1)))
    front = [np.sum(np.sum(bearings * _in_query(points, pose), -1) > 0, -1) for pose in poses]
    return np.where((front[1] > front[0])[..., None], poses[1], poses[0])


def _params(w: np.ndarray) -> np.ndarray:
    c, s, ux, uy = w[..., 0], w[..., 1], w[..., 2], w[..., 3]
    # t = -R u with R = [[c, -s], [s, c]]
    return np.stack([-(c * ux - s * uy), -(s * ux + c * uy), np.arctan2(s, c)], -1)


def _in_query(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Points (..., K, 3) of the place frame in the query frame at ``pose`` (..., 3)."""
    t = np.concatenate([pose[..., :2], np.zeros(pose.shape[:-1] + (1,))], -1)
    Rt = np.swapaxes(_rotation(pose[..., 2]), -1, -2)
    return np.einsum("...ij,...kj->...ki", Rt, points - t[..., None, :])


def linear_pose(points: np.ndarray, bearings: np.ndarray) -> np.ndarray:
    """Least-squares linear planar pose ``(x, y, theta)`` of the query in the points' frame, shape (3,).

    Parameters
    ----------
    points : ndarray, shape (K, 3), K >= 2
        Points in the place frame [m].
    bearings : ndarray, shape (K, 3)
        Their unit bearings in the query frame.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    bearings = np.asarray(bearings, dtype=np.float64).reshape(-1, 3)
    if len(points) < 2:
        raise ValueError(f"linear_pose needs at least 2 points, got {len(points)}")
    return _solve(points, bearings)


def _residuals(points: np.ndarray, bearings: np.ndarray, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Residuals ``n(X_q) - b`` (K, 3) and their Jacobian (K, 3, 3) in ``(x, y, theta)``."""
    q = _in_query(points, pose)
    norm = np.linalg.norm(q, axis=1, keepdims=True)
    n = q / norm
    c, s = np.cos(pose[2]), np.sin(pose[2])
    d = points - np.array([pose[0], pose[1], 0.0])
    dq = np.zeros((len(points), 3, 3))  # dX_q / d(x, y, theta)
    dq[:, :2, 0] = [-c, s]
    dq[:, :2, 1] = [-s, -c]
    dq[:, 0, 2] = -s * d[:, 0] + c * d[:, 1]
    dq[:, 1, 2] = -c * d[:, 0] - s * d[:, 1]
    proj = (np.eye(3) - n[:, :, None] * n[:, None, :]) / norm[:, :, None]
    return n - bearings, proj @ dq


def refine_pose(
    points: np.ndarray, bearings: np.ndarray, pose: np.ndarray, iterations: int = 10
) -> tuple[np.ndarray, np.ndarray, float]:
    """Gauss-Newton on the bearing residuals from ``pose``.

    Parameters
    ----------
    points : ndarray, shape (K, 3), K >= 2
        Points in the place frame [m].
    bearings : ndarray, shape (K, 3)
        Their unit bearings in the query frame.
    pose : array-like, shape (3,)
        Start ``(x, y, theta)`` [m, rad].
    iterations : int
        Gauss-Newton steps at most.

    Returns
    -------
    pose : ndarray, shape (3,)
    normal : ndarray, shape (3, 3)
        ``J^T J`` at the estimate [per unit bearing variance].
    rss : float
        Sum of squared residuals (chord lengths, about angles in rad).
    """
    pose = np.asarray(pose, dtype=np.float64).copy()
    for _ in range(iterations):
        r, J = _residuals(points, bearings, pose)
        J = J.reshape(-1, 3)
        step = np.linalg.lstsq(J, -r.reshape(-1), rcond=None)[0]
        pose += step
        if np.abs(step).max() < 1e-9:
            break
    r, J = _residuals(points, bearings, pose)
    J = J.reshape(-1, 3)
    pose[2] = np.angle(np.exp(1j * pose[2]))
    return pose, J.T @ J, float(np.sum(r**2))


def _errors(points: np.ndarray, bearings: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Angle [rad] between each bearing and the direction to its point, per pose, shape (H, K)."""
    q = _in_query(points, poses)
    cos = np.sum(q * bearings, -1) / np.maximum(np.linalg.norm(q, axis=-1), 1e-12)
    return np.arccos(np.clip(cos, -1.0, 1.0))


def locate(
    points: np.ndarray, bearings: np.ndarray, threshold_deg: float, iterations: int, seed: int,
    min_inliers: int, sigma_floor_deg: float,
) -> PlanarPose | None:  # fmt: skip
    """Robust planar pose of the query from the bearings of known points; None if too weak.

    RANSAC over 2-point linear solutions (``iterations`` samples), Gauss-Newton on the consensus
    set, inliers re-selected at the refined pose and refined again. Covariance
    ``sigma^2 (J^T J)^-1`` with ``sigma`` the inliers' RMS bearing error, at least
    ``sigma_floor_deg``; with fewer than ``min_inliers`` inliers, or a singular fit, None.

    Parameters
    ----------
    points : ndarray, shape (K, 3)
        Points in the place frame [m].
    bearings : ndarray, shape (K, 3)
        Their unit bearings in the query frame.
    threshold_deg : float
        Inlier bearing error [deg].
    iterations : int
        RANSAC samples.
    seed : int
        Seed of the samples.
    min_inliers : int
        Least inliers of a pose (at least 3).
    sigma_floor_deg : float
        Least bearing error of the covariance [deg].
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    bearings = np.asarray(bearings, dtype=np.float64).reshape(-1, 3)
    k = len(points)
    if k < max(min_inliers, 3):
        return None
    rng = np.random.default_rng(seed)
    sample = np.argsort(rng.random((iterations, k)), axis=1)[:, :2]
    poses = _solve(points[sample], bearings[sample])
    tol = np.radians(threshold_deg)
    inliers = _errors(points, bearings, poses) < tol  # (H, K)
    best = inliers[np.argmax(inliers.sum(axis=1))]
    if best.sum() < max(min_inliers, 3):
        return None
    pose = linear_pose(points[best], bearings[best])
    for _ in range(2):
        pose, normal, rss = refine_pose(points[best], bearings[best], pose)
        refit = _errors(points, bearings, pose[None])[0] < tol
        if refit.sum() < max(min_inliers, 3):
            return None
        if np.array_equal(refit, best):
            break
        best = refit
    pose, normal, rss = refine_pose(points[best], bearings[best], pose)
    m = int(best.sum())
    if np.linalg.cond(normal) > 1e12:
        return None
    variance = max(rss / max(2 * m - 3, 1), np.radians(sigma_floor_deg) ** 2)
    return PlanarPose(se2(*pose), variance * np.linalg.inv(normal), best, float(np.degrees(np.sqrt(rss / m))))
