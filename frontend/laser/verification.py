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
]


def translation_condition(information: np.ndarray) -> float:
    """Condition number of the (x, y) block of a Pose2 information matrix (inf when singular)."""
    w = np.linalg.eigvalsh(np.asarray(information, dtype=np.float64)[:2, :2])
    return float(w[1] / w[0]) if w[0] > 0 else float("inf")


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


def icp_fit_accepted(res, config: LaserBayesConfig) -> bool:
    """Whether an ICP result (``scan_matching.IcpResult``) passes the fitness and degeneracy bounds.

    Converged, inlier fraction at least ``icp_min_inliers``, RMSE at most ``icp_max_rmse``,
    translation at most ``icp_max_translation`` and translation condition at most
    ``icp_max_condition``.
    """
    c = config
    return bool(
        res.converged
        and res.inlier_fraction >= c.icp_min_inliers
        and res.rmse <= c.icp_max_rmse
        and np.linalg.norm(res.T_target_source[:2, 2]) <= c.icp_max_translation
        and translation_condition(res.information) <= c.icp_max_condition
    )


def odometry_chi2(
    T_odom_query: np.ndarray,
    T_odom_match: np.ndarray,
    path: float,
    T_match_query: np.ndarray,
    config: LaserBayesConfig,
) -> float:
    """Squared Mahalanobis distance of ``T_match_query`` from the odometry's relative pose.

    The odometry's relative pose between the two scans, ``path`` [m] driven apart, has sigmas
    ``odometry_sigma_xy * path + odometry_sigma_xy_quadratic * path**2`` and
    ``odometry_sigma_theta * path``, each at least ``odometry_sigma_floor``.
    """
    s_xy, s_th = odometry_sigmas(path, config)
    return planar_chi2(relative(relative(T_odom_match, T_odom_query), T_match_query), s_xy, s_th)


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
