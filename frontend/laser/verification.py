"""Checks on a scan-matched loop: degeneracy of the alignment and agreement with the odometry.

Pure functions used by method ``laser-bayes`` (``frontend.methods.laser_bayes``) to decide
whether an ICP alignment becomes a loop constraint.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from loopgraph.frontend.geometry import relative, se2_params, wrap_angle
from loopgraph.frontend.laser.config import LaserBayesConfig

__all__ = [
    "cycle_error",
    "planar_chi2",
    "translation_condition",
    "icp_fit_accepted",
    "odometry_chi2",
    "odometry_sigmas",
    "cycle_chi2",
    "heading_bias_moments",
    "heading_bias_levers",
    "odometry_excludes",
]

# rotation by +90 deg: d(R(e) v)/de at e = 0
_J = np.array([[0.0, -1.0], [1.0, 0.0]])


def translation_condition(information: np.ndarray) -> float:
    """Condition number of the (x, y) block of a Pose2 information matrix (inf when singular)."""
    w = np.linalg.eigvalsh(np.asarray(information, dtype=np.float64)[:2, :2])
    return float(w[1] / w[0]) if w[0] > 0 else float("inf")


def stated_sigma(information: np.ndarray, scale: float) -> float:
    """Largest position standard deviation [m] a loop states: the square root of the largest
    eigenvalue of the (x, y) block of ``inv(information * scale)`` (inf when singular)."""
    covariance = np.linalg.pinv(np.asarray(information, dtype=np.float64) * scale)[:2, :2]
    w = np.linalg.eigvalsh(covariance)
    return float(np.sqrt(w[1])) if np.all(np.isfinite(w)) and w[0] > 0 else float("inf")


def planar_chi2(T_error: np.ndarray, sigma_xy: float, sigma_theta: float) -> float:
    """Squared Mahalanobis norm of an SE(2) error pose, shape (3, 3), with isotropic sigmas [m, rad]."""
    err = se2_params(T_error)
    return float((err[0] ** 2 + err[1] ** 2) / sigma_xy**2 + wrap_angle(err[2]) ** 2 / sigma_theta**2)


def cycle_error(T_m1_q1: np.ndarray, T_m2_q2: np.ndarray, odo_q1, odo_q2, odo_m1, odo_m2) -> np.ndarray:
    """Error pose of the cycle closed by two loop matches and the odometry between them, (3, 3).

    ``T_m1_q1 T_q1_q2 (T_m1_m2 T_m2_q2)^-1``: the identity when both matches agree with the
    odometry poses ``odo_*`` (each (3, 3)).
    """
    return relative(T_m1_q1 @ relative(odo_q1, odo_q2), relative(odo_m1, odo_m2) @ T_m2_q2)


def icp_fit_accepted(res, config: LaserBayesConfig, min_inliers: float | None = None) -> bool:
    """Whether an ICP result (``scan_matching.IcpResult``) passes the fitness and degeneracy bounds.

    Converged, inlier fraction at least ``min_inliers`` (``icp_min_inliers`` when None), RMSE at
    most ``icp_max_rmse``, translation at most ``icp_max_translation`` and translation condition
    at most ``icp_max_condition``; with ``icp_max_sigma``, a stated position sigma at most that.
    """
    c = config
    return bool(
        res.converged
        and res.inlier_fraction >= (c.icp_min_inliers if min_inliers is None else min_inliers)
        and res.rmse <= c.icp_max_rmse
        and np.linalg.norm(res.T_target_source[:2, 2]) <= c.icp_max_translation
        and translation_condition(res.information) <= c.icp_max_condition
        and (not c.icp_max_sigma or stated_sigma(res.information, c.information_scale) <= c.icp_max_sigma)
    )


def odometry_chi2(
    T_odom_query: np.ndarray,
    T_odom_match: np.ndarray,
    path: float,
    T_match_query: np.ndarray,
    config: LaserBayesConfig,
    levers: np.ndarray | None = None,
) -> float:
    """Squared Mahalanobis distance of ``T_match_query`` from the odometry's relative pose.

    The odometry's relative pose between the two scans, ``path`` [m] driven apart, has sigmas
    ``odometry_sigmas(path, config)``. With ``levers`` (``heading_bias_levers``; used when
    ``config.odometry_bias_correction``) the odometry's translation is first corrected for the
    constant heading bias ``b`` that explains the heading difference between the odometry and
    ``T_match_query``, ``b = (theta_odometry - theta_match) / path``: the drifting heading
    displaced the position by ``b levers[0] + b^2 / 2 levers[1]``. The heading term is
    unchanged, so a large ``b`` still costs its heading chi-square.
    """
    s_xy, s_th = odometry_sigmas(path, config)
    T_odo = relative(T_odom_match, T_odom_query)
    if levers is not None and config.odometry_bias_correction and path > 0:
        T = np.asarray(T_match_query, dtype=np.float64)
        bias = wrap_angle(np.arctan2(T_odo[1, 0], T_odo[0, 0]) - np.arctan2(T[1, 0], T[0, 0])) / path
        T_odo = T_odo.copy()
        T_odo[:2, 2] -= bias * levers[0] + 0.5 * bias**2 * levers[1]
    return planar_chi2(relative(T_odo, T_match_query), s_xy, s_th)


def odometry_excludes(
    T_odom_query: np.ndarray,
    T_odom_match: np.ndarray,
    path,
    config: LaserBayesConfig,
    gate: float,
    levers: np.ndarray | None = None,
):
    """Whether no alignment ICP may accept can pass the odometry gate (then ICP is skipped).

    An accepted alignment moves at most ``icp_max_translation``, so its translation error
    against the odometry's relative pose ``t`` is at least ``|t| - icp_max_translation``. With
    the bias correction (``levers`` and ``config.odometry_bias_correction``) the odometry's
    translation depends on the alignment's heading through the bias ``b``, whose heading term
    is ``(b path)^2 / s_theta^2``: the bound is the smallest chi-square over a grid of ``b`` in
    ``|b| <= sqrt(gate) s_theta / path``, each cell taken at its most favourable point (the
    corrected translation moves at most ``h / 2 (|levers[0]| + |b|max |levers[1]|)`` within a
    cell of width ``h``), so the test is exact: it never excludes a pose the gate would pass.

    Parameters
    ----------
    T_odom_query : ndarray, shape (3, 3)
    T_odom_match : ndarray, shape (3, 3) or (N, 3, 3)
        One match scan's odometry pose, or a stack of them (one query against N matches, the
        arithmetic of each the one of a single call).
    path : float or ndarray, shape (N,)
        Distance driven between the query and each match [m].
    levers : ndarray, shape (2, 2) or (N, 2, 2), optional
        ``heading_bias_levers`` of each pair.

    Returns
    -------
    bool, or ndarray of bool, shape (N,), for a stack.
    """
    c = config
    T_m = np.asarray(T_odom_match, dtype=np.float64)
    if T_m.ndim == 3:
        path = np.asarray(path, dtype=np.float64)
        out = np.zeros(len(T_m), dtype=bool)
        if not np.isfinite(gate) or len(T_m) == 0:
            return out
        if levers is None or not c.odometry_bias_correction:
            return np.array(
                [odometry_excludes(T_odom_query, T, d, c, gate) for T, d in zip(T_m, path, strict=True)], bool
            )
        moving = path > 0
        out[moving] = _bias_grid_excludes(T_odom_query, T_m[moving], path[moving], c, gate, levers[moving])
        for k in np.flatnonzero(~moving):
            out[k] = odometry_excludes(T_odom_query, T_m[k], float(path[k]), c, gate, levers[k])
        return out
    if not np.isfinite(gate):
        return False
    if levers is None or not c.odometry_bias_correction or path <= 0:
        s_xy, _ = odometry_sigmas(path, c)
        t = relative(T_m, T_odom_query)[:2, 2]
        return max(0.0, float(np.linalg.norm(t)) - c.icp_max_translation) ** 2 / s_xy**2 > gate
    return bool(_bias_grid_excludes(T_odom_query, T_m[None], np.array([path]), c, gate, levers[None])[0])


def _float_squares(values: np.ndarray) -> np.ndarray:
    """``v ** 2`` of each entry as a Python float squares it (libm ``pow``, which differs from
    ``v * v`` in the last bit for about 0.1 % of values): a stack then rounds as single calls do."""
    values = np.asarray(values, dtype=np.float64)
    return np.array([v**2 for v in values.ravel().tolist()]).reshape(values.shape)


def _bias_grid_excludes(T_odom_query, T_odom_match, path, config, gate, levers) -> np.ndarray:
    """The bias-grid bound of ``odometry_excludes`` for N matches, all with ``path`` > 0, (N,) bool."""
    c = config
    quadratic = c.odometry_sigma_xy_quadratic * _float_squares(path)
    s_xy = np.maximum(float(c.odometry_sigma_floor[0]), c.odometry_sigma_xy * path + quadratic)
    s_th = np.maximum(float(c.odometry_sigma_floor[1]), c.odometry_sigma_theta * path)
    t = relative(T_odom_match, T_odom_query)[:, :2, 2]
    b_max = np.minimum(np.pi, np.sqrt(gate) * s_th) / path
    b = np.linspace(-b_max, b_max, 65, axis=1)  # (N, 65)
    h = b[:, 1] - b[:, 0]
    corrected = t[:, None] - b[..., None] * levers[:, None, 0] - 0.5 * (b**2)[..., None] * levers[:, None, 1]
    lengths = np.linalg.norm(levers, axis=2)
    slack = c.icp_max_translation + 0.5 * h * (lengths[:, 0] + b_max * lengths[:, 1])
    distance = np.maximum(0.0, np.linalg.norm(corrected, axis=2) - slack[:, None])
    heading = (np.maximum(0.0, np.abs(b) - 0.5 * h[:, None]) * path[:, None]) ** 2
    heading = heading / _float_squares(s_th)[:, None]
    return np.min(distance**2 / _float_squares(s_xy)[:, None] + heading, axis=1) > gate


def heading_bias_moments(moments: np.ndarray, path: float, step: np.ndarray, length: float) -> np.ndarray:
    """The path moments of the odometry after one more step, shape (2, 2) [m^2, m^3].

    Parameters
    ----------
    moments : ndarray, shape (2, 2)
        ``(sum_j s_j d_j, sum_j s_j^2 d_j)`` over the steps so far (zeros before the first):
        each step ``d_j`` (world odometry frame) weighted by the path ``s_j`` at its midpoint.
    path : float
        Path driven before the new step [m].
    step : ndarray, shape (2,)
        The new step in the world odometry frame [m].
    length : float
        Its length [m].
    """
    mid = path + 0.5 * length
    return np.asarray(moments) + np.stack([mid * step, mid**2 * step])


def heading_bias_levers(
    T_odom_match: np.ndarray,
    T_odom_query: np.ndarray,
    path_match: float,
    moments_match: np.ndarray,
    moments_query: np.ndarray,
) -> np.ndarray:
    """Odometry translation error per heading bias between two scans, shape (2, 2) [m^2, m^3].

    A heading error that grows by ``b`` [rad/m] along the path, ``e(s) = b (s - s_match)``,
    rotates every later step by ``e_j = e(s_j)``: the true step is ``R(-e_j) d_j`` for the
    odometry's step ``d_j``. The odometry's position of the query in the match's frame is then
    off by ``R_match^T sum_j (I - R(-e_j)) d_j = b levers[0] + b^2 / 2 levers[1]`` to second
    order, with ``levers[0] = R_match^T J sum_j (s_j - s_match) d_j`` (``J`` the rotation by
    90 deg) and ``levers[1] = R_match^T sum_j (s_j - s_match)^2 d_j``, the sums over the steps
    between the two scans, and its heading by ``b * path``. The
    sums come from the moments of ``heading_bias_moments`` at the two scans. A systematic
    heading bias (unequal wheel diameters, Borenstein & Feng's UMBmark; a gyro bias) makes the
    position error of odometry grow with the square of the path; this is that error in its
    own direction and size, where a quadratic sigma allows it in every direction.

    The match side may be a stack (``T_odom_match`` (N, 3, 3), ``path_match`` (N,),
    ``moments_match`` (N, 2, 2); the result (N, 2, 2)), each pair's levers bit for bit those of
    a single call.
    """
    T_m, T_q = np.asarray(T_odom_match, dtype=np.float64), np.asarray(T_odom_query, dtype=np.float64)
    dm = np.asarray(moments_query, dtype=np.float64) - np.asarray(moments_match, dtype=np.float64)
    dp = T_q[:2, 2] - T_m[..., :2, 2]
    s = np.asarray(path_match, dtype=np.float64)[..., None]
    first = dm[..., 0, :] - s * dp
    second = dm[..., 1, :] - 2 * s * dm[..., 0, :] + _float_squares(s) * dp
    R_t = np.swapaxes(T_m[..., :2, :2], -1, -2)
    # stacked matmuls: each pair's product rounds as a single pair's would
    return np.stack([(R_t @ (_J @ first[..., None]))[..., 0], (R_t @ second[..., None])[..., 0]], axis=-2)


def odometry_sigmas(path: float, config: LaserBayesConfig) -> tuple[float, float]:
    """Sigmas [m, rad] of the odometry's relative pose between two scans ``path`` [m] apart.

    ``odometry_sigma_xy * path + odometry_sigma_xy_quadratic * path**2`` and
    ``odometry_sigma_theta * path``, each at least ``odometry_sigma_floor``.
    """
    c = config
    s_xy = c.odometry_sigma_xy * path + c.odometry_sigma_xy_quadratic * path**2
    s_xy = max(float(c.odometry_sigma_floor[0]), s_xy)
    s_th = max(float(c.odometry_sigma_floor[1]), c.odometry_sigma_theta * path)
    return s_xy, s_th


def cycle_chi2(
    first: tuple[int, int, np.ndarray],
    second: tuple[int, int, np.ndarray],
    odometry: Sequence[np.ndarray | None],
    path: Sequence[float],
    sigma: Sequence[float],
) -> float:
    """Squared Mahalanobis error of the cycle closed by two matches and the odometry between them.

    ``first`` and ``second`` are ``(query slot, match slot, T_match_query)``; ``odometry`` and
    ``path`` hold each slot's odometry pose (None if unknown) and distance driven [m]. The cycle
    ``T_m1_q1 T_q1_q2 (T_m1_m2 T_m2_q2)^-1`` is the identity when both matches are right; its
    sigmas are ``a + b L`` [m] and ``c + d L`` [rad] for ``sigma = (a, b, c, d)`` and the path
    ``L`` along both legs. NaN when a slot has no odometry.
    """
    (q1, m1, T1), (q2, m2, T2) = first, second
    if any(odometry[k] is None for k in (q1, m1, q2, m2)):
        return float("nan")
    error = cycle_error(T1, T2, odometry[q1], odometry[q2], odometry[m1], odometry[m2])
    length = abs(path[q2] - path[q1]) + abs(path[m2] - path[m1])
    a, b, cc, d = (float(v) for v in sigma)
    return planar_chi2(error, a + b * length, cc + d * length)
