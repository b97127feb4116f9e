"""The covariance of each odometry increment, following the motion that produced it.

A fixed noise per step (``odometry_sigmas``) states the same uncertainty for a robot standing
still and for one that drove a metre and turned; a robust back end that gates loops by chi-square
(``staged``) then rejects correct loops wherever the real drift exceeds the stated one. Here each
increment's covariance has three terms, in GTSAM's tangent of the increment ``(x, y, theta)``
(a right perturbation: ``T_measured = T_true * Exp(xi)``):

1. **Random motion noise**: the odometry motion model of Thrun, Burgard & Fox, *Probabilistic
   Robotics*, table 5.6, in the standard-deviation form of ``frontend.datasets.odometry_noise``
   (``motion_model_parts``: the increment split into ``rot1, trans, rot2``, each with a deviation
   ``alpha1*|rot| + alpha2*trans`` or ``alpha3*trans + alpha4*(|rot1| + |rot2|)``), propagated with
   the Jacobian of ``Rot(rot1) Trans(trans) Rot(rot2)`` with respect to the three parts::

       J = [[trans sin rot2,  cos rot2, 0],
            [trans cos rot2, -sin rot2, 0],
            [1,               0,        1]]

   (``rot1`` moves the end by the adjoint of ``Trans(trans) Rot(rot2)``, ``trans`` along the
   heading of travel seen from the end, ``rot2`` the end's heading alone).
2. **Systematic heading drift**: wheel odometry turns by a roughly constant ``b`` rad per metre
   (unequal wheel radii), so the heading error over a path of length ``L`` is ``b*L``, which a
   per-step random model (error ``~ sqrt(L)``) underestimates over a long loop. A pose graph of
   poses alone cannot hold a constant bias, so it enters as a heading random walk whose variance
   over ``drift_length`` metres equals the bias's squared error there: heading variance
   ``b**2 * drift_length * trans`` per increment. Loops shorter than ``drift_length`` are stated
   more uncertain than the bias makes them, longer ones less.
3. **Floors** ``floor_sigmas**2`` on the diagonal, so that a standing robot's increment still has a
   positive-definite covariance (and its information stays finite).

Deviation from the book: it states variances ``alpha1*rot**2 + alpha2*trans**2``; the
standard-deviation form (as ``sample_motion_model`` and ROS AMCL use) is kept here so that the
stated covariance matches the repository's odometry sampler, and rotations are folded to
[0, pi/2] in the noise terms (reversing is not a half turn of noise).
"""

from __future__ import annotations

import numpy as np

from loopgraph.backend.config import BackendConfig
from loopgraph.frontend.datasets.odometry_noise import OdometryNoise, motion_model_parts
from loopgraph.frontend.geometry import relative, se2_params

__all__ = ["motion_covariances", "increment_covariances", "odometry_noise"]


def motion_covariances(
    increments: np.ndarray,
    alphas: tuple[float, float, float, float],
    floor_sigmas: tuple[float, float, float],
    heading_drift: float = 0.0,
    drift_length: float = 0.0,
    min_translation: float = 0.01,
) -> np.ndarray:
    """Covariance of each SE(2) odometry increment in its tangent ``(x, y, theta)``.

    Parameters
    ----------
    increments : ndarray, shape (M, 3)
        ``(dx, dy, dtheta)`` of each increment in the frame of the pose before [m, m, rad].
    alphas : tuple of 4 float
        The motion model's ``alpha1`` [rad/rad], ``alpha2`` [rad/m], ``alpha3`` [m/m], ``alpha4``
        [m/rad] (``OdometryNoise``).
    floor_sigmas : tuple of 3 float
        Standard deviations added in quadrature to every increment [m, m, rad].
    heading_drift : float
        Systematic heading drift ``b`` [rad/m]; 0: none.
    drift_length : float
        Path length [m] over which the heading random walk matches the drift ``b * L``.
    min_translation : float
        Below this translation [m] an increment counts as a rotation in place (``rot1 = 0``).

    Returns
    -------
    ndarray, shape (M, 3, 3)
        Symmetric positive-definite covariances [m^2, m rad, rad^2].
    """
    increments = np.asarray(increments, dtype=np.float64).reshape(-1, 3)
    noise = OdometryNoise(*alphas, heading_bias=0.0, scale_bias=0.0, min_translation=min_translation)
    # the Jacobian in the end's frame depends on rot2 and trans only, not on rot1
    _, trans, rot2, std1, std_t, std2 = motion_model_parts(*increments.T, noise)
    s, c = np.sin(rot2), np.cos(rot2)
    jac = np.zeros((len(trans), 3, 3))
    jac[:, 0, 0], jac[:, 1, 0], jac[:, 2, 0] = trans * s, trans * c, 1.0
    jac[:, 0, 1], jac[:, 1, 1] = c, -s
    jac[:, 2, 2] = 1.0
    parts = np.stack([std1**2, std_t**2, std2**2], axis=1)
    cov = np.einsum("mik,mk,mjk->mij", jac, parts, jac)
    cov[:, 2, 2] += heading_drift**2 * drift_length * trans
    cov += np.diag(np.asarray(floor_sigmas, dtype=np.float64) ** 2)
    return cov


def increment_covariances(
    poses: np.ndarray,
    alphas: tuple[float, float, float, float],
    floor_sigmas: tuple[float, float, float],
    heading_drift: float = 0.0,
    drift_length: float = 0.0,
) -> np.ndarray:
    """``motion_covariances`` of the increments between consecutive SE(2) poses.

    Parameters
    ----------
    poses : ndarray, shape (N, 3, 3)
        Odometry ``T_odom_body``.
    alphas, floor_sigmas, heading_drift, drift_length
        As ``motion_covariances``.

    Returns
    -------
    ndarray, shape (N - 1, 3, 3)
    """
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (3, 3):
        raise ValueError(f"the motion model needs SE(2) poses (N, 3, 3), got {poses.shape}")
    if len(poses) < 2:
        return np.zeros((0, 3, 3))
    increments = se2_params(relative(poses[:-1], poses[1:]))
    return motion_covariances(increments, alphas, floor_sigmas, heading_drift, drift_length)


def odometry_noise(odometry: np.ndarray, config: BackendConfig) -> np.ndarray:
    """The odometry noise ``build_pose_graph`` takes, as ``config`` states it.

    Parameters
    ----------
    odometry : ndarray, shape (N, 3, 3) or (N, 4, 4)
        Odometry ``T_odom_body``.
    config : BackendConfig
        ``odometry_noise`` and its parameters.

    Returns
    -------
    ndarray, shape (N - 1, 3, 3), (3,) or (6,)
        ``"motion"`` on SE(2): each increment's covariance. ``"fixed"``: ``odometry_sigmas``.
        SE(3) odometry always gets fixed sigmas (the motion model is planar), ``(theta, theta,
        theta, x, y, y)`` in GTSAM's ``(rx, ry, rz, x, y, z)`` order; so does ``solver =
        "mcl"``, whose particle spread was measured with them (``backend.mcl``,
        ``tests/eval/test_mcl_process.py``).
    """
    odometry = np.asarray(odometry, dtype=np.float64)
    x, y, theta = config.odometry_sigmas
    if odometry.shape[1:] == (4, 4):
        return np.array([theta, theta, theta, x, y, y])
    if config.odometry_noise == "fixed" or config.solver == "mcl":
        return np.array([x, y, theta])
    return increment_covariances(
        odometry,
        config.odometry_alphas,
        config.odometry_floor_sigmas,
        config.odometry_heading_drift,
        config.odometry_drift_length,
    )
