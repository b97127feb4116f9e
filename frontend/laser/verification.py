"""Checks on a scan-matched loop: degeneracy of the alignment and agreement with the odometry.

Pure functions used by method ``laser-bayes`` (``frontend.methods.laser_bayes``) to decide
whether an ICP alignment becomes a loop constraint.
"""

from __future__ import annotations

import numpy as np

from loopgraph.frontend.geometry import relative, se2_params, wrap_angle

__all__ = ["cycle_error", "planar_chi2", "translation_condition"]


def translation_condition(information: np.ndarray) -> float:
    """Condition number of the (x, y) block of a Pose2 information matrix (inf when singular)."""
    w = np.linalg.eigvalsh(np.asarray(information, dtype=np.float64)[:2, :2])
    return float(w[1] / w[0]) if w[0] > 0 else float("inf")


def planar_chi2(T_error: np.ndarray, sigma_xy: float, sigma_theta: float) -> float:
    """Squared Mahalanobis norm of an SE(2) error pose, shape (3, 3), with isotropic sigmas [m, rad]."""
    err = se2_params(T_error)
    return float((err[0] ** 2 + err[1] ** 2) / sigma_xy**2 + wrap_angle(err[2]) ** 2 / sigma_theta**2)


def cycle_error(
    T_m1_q1: np.ndarray, T_m2_q2: np.ndarray, odo_q1, odo_q2, odo_m1, odo_m2
) -> np.ndarray:
    """Error pose of the cycle closed by two loop matches and the odometry between them, (3, 3).

    ``T_m1_q1 T_q1_q2 (T_m1_m2 T_m2_q2)^-1``: the identity when both matches agree with the
    odometry poses ``odo_*`` (each (3, 3)).
    """
    return relative(T_m1_q1 @ relative(odo_q1, odo_q2), relative(odo_m1, odo_m2) @ T_m2_q2)
