"""Drifting odometry made from reference poses: a seeded, documented error model.

Used where a dataset has real sensor data but no usable raw odometry (the CARMEN corrected
logs): the reference increments between frames are corrupted by the standard odometry motion
model plus systematic heading and scale biases, so that loop closure has drift to correct.
``sample_motion_model`` is that model's sampling step alone; the synthetic world's wheel
odometry (``frontend.datasets.synthetic``) draws its noise with it too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from loopgraph.frontend.geometry import relative, se2, se2_params, wrap_angle

__all__ = ["OdometryNoise", "motion_model_parts", "reference_plus_noise", "sample_motion_model"]


@dataclass(frozen=True)
class OdometryNoise:
    """Seeded odometry error model for ``reference_plus_noise``.

    The random part is the odometry motion model of Thrun, Burgard & Fox, *Probabilistic
    Robotics* (table 5.6, ``sample_motion_model_odometry``, standard-deviation form): each increment
    is split into ``rot1, trans, rot2`` and perturbed with zero-mean Gaussian noise of standard
    deviation ``alpha1*|rot| + alpha2*trans`` (rotations) and ``alpha3*trans +
    alpha4*(|rot1| + |rot2|)`` (translation). As in ROS AMCL, ``rot1`` is 0 below
    ``min_translation`` and rotations enter the noise folded to [0, pi/2] so that reversing or
    rotating in place is not noisier than driving forward. On top, two systematic errors that
    make odometry drift: ``scale_bias`` multiplies every translation by ``1 + scale_bias``, and
    ``heading_bias`` adds ``heading_bias * trans`` to the heading (half before, half after the
    translation), as unequal wheel radii do.

    Attributes
    ----------
    alpha1, alpha2 : float
        Rotation noise per rotation [rad/rad] and per translation [rad/m].
    alpha3, alpha4 : float
        Translation noise per translation [m/m] and per rotation [m/rad].
    heading_bias : float
        Systematic heading drift [rad/m].
    scale_bias : float
        Systematic translation scale error (fraction, > -1).
    min_translation : float
        Below this translation [m] an increment counts as a rotation in place.

    The defaults drift Intel's 500 m run by an ATE (after rigid alignment) of 2.0-6.4 m over
    seeds 0-99 (median 4.1 m; seed 0: 2.4 m); ACES median 5.6 m, CSAIL 6.2 m.
    """

    alpha1: float = 0.005
    alpha2: float = 0.005
    alpha3: float = 0.02
    alpha4: float = 0.002
    heading_bias: float = 0.003
    scale_bias: float = 0.01
    min_translation: float = 0.01

    def __post_init__(self) -> None:
        for name in ("alpha1", "alpha2", "alpha3", "alpha4", "min_translation"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"OdometryNoise.{name} must be finite and >= 0, got {value}")
        if not np.isfinite(self.heading_bias):
            raise ValueError(f"OdometryNoise.heading_bias must be finite, got {self.heading_bias}")
        if not (np.isfinite(self.scale_bias) and self.scale_bias > -1):
            raise ValueError(f"OdometryNoise.scale_bias must be > -1, got {self.scale_bias}")


def _fold(rot: np.ndarray, fold: bool) -> np.ndarray:
    """|rot|, folded to [0, pi/2] when ``fold`` (reversing is not a half turn of noise)."""
    return np.minimum(np.abs(rot), np.pi - np.abs(rot)) if fold else np.abs(rot)


def motion_model_parts(
    dx: np.ndarray, dy: np.ndarray, dtheta: np.ndarray, noise: OdometryNoise, fold_rotations: bool = True
) -> tuple[np.ndarray, ...]:
    """The motion model's split of each increment and the standard deviation of each part.

    The split and the noise of ``sample_motion_model`` (see ``OdometryNoise``): ``rot1`` is 0
    below ``noise.min_translation``; the biases are not part of it. ``backend.odometry_covariance``
    propagates these deviations to the increment's tangent.

    Parameters
    ----------
    dx, dy, dtheta : ndarray, shape (M,)
        Increments in the frame of the pose before [m, m, rad]; ``dtheta`` in [-pi, pi].
    noise : OdometryNoise
        Its alphas and ``min_translation``.
    fold_rotations : bool
        Fold rotations to [0, pi/2] in the noise terms (as ROS AMCL does).

    Returns
    -------
    rot1, trans, rot2, std_rot1, std_trans, std_rot2 : ndarray, shape (M,)
        The parts [rad, m, rad] and their standard deviations [rad, m, rad].
    """
    trans = np.hypot(dx, dy)
    rot1 = np.where(trans < noise.min_translation, 0.0, np.arctan2(dy, dx))
    rot2 = wrap_angle(dtheta - rot1)
    fold1, fold2 = _fold(rot1, fold_rotations), _fold(rot2, fold_rotations)
    std1 = noise.alpha1 * fold1 + noise.alpha2 * trans
    std_t = noise.alpha3 * trans + noise.alpha4 * (fold1 + fold2)
    std2 = noise.alpha1 * fold2 + noise.alpha2 * trans
    return rot1, trans, rot2, std1, std_t, std2


def sample_motion_model(
    dx: np.ndarray,
    dy: np.ndarray,
    dtheta: np.ndarray,
    noise: OdometryNoise,
    rng: np.random.Generator,
    *,
    fold_rotations: bool = True,
    bias_before: float = 0.5,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One noisy draw of the odometry motion model for each true increment.

    Each increment is split into ``rot1, trans, rot2`` (``rot1`` is 0 below
    ``noise.min_translation``), and each part gets zero-mean Gaussian noise of standard deviation
    ``alpha1*|rot| + alpha2*trans`` (rotations) and ``alpha3*trans + alpha4*(|rot1| + |rot2|)``
    (translation), see ``OdometryNoise``. The translation is then scaled by ``1 + scale_bias``
    and ``heading_bias * trans`` is added to the heading, the share ``bias_before`` of it to
    ``rot1`` and the rest to ``rot2``. Chaining the parts into poses is the caller's: the callers
    compose differently (matrices or accumulated headings) and their numbers must not change.

    Callers:

    - ``reference_plus_noise`` (CARMEN ``reference+noise``): its ``OdometryNoise``, the
      defaults ``fold_rotations=True`` and ``bias_before=0.5``, ``default_rng(seed)``.
    - the synthetic world's odometry: ``alpha1 = r``, ``alpha2 = 0.1 r`` (``r`` its
      ``odometry_rotation_noise``), ``alpha3`` its ``odometry_translation_noise``, ``alpha4 = 0``,
      its ``heading_bias``, ``scale_bias = 0``, ``min_translation = 1e-12``;
      ``fold_rotations=False``, ``bias_before=0.0`` (the whole bias after the translation).

    Parameters
    ----------
    dx, dy, dtheta : ndarray, shape (M,)
        True increments in the frame of the pose before [m, m, rad]; ``dtheta`` in [-pi, pi].
    noise : OdometryNoise
        Noise and bias parameters.
    rng : numpy.random.Generator
        Source of the ``(M, 3)`` standard normal draws (columns: rot1, trans, rot2).
    fold_rotations : bool
        Fold rotations to [0, pi/2] in the noise terms (as ROS AMCL does).
    bias_before : float
        Share of the heading bias applied before the translation.

    Returns
    -------
    rot1, trans, rot2 : ndarray, shape (M,)
        The noisy first rotation [rad], translation [m] and second rotation [rad].
    """
    rot1, trans, rot2, std1, std_t, std2 = motion_model_parts(dx, dy, dtheta, noise, fold_rotations)
    z = rng.standard_normal((len(trans), 3))
    rot1_hat = rot1 + std1 * z[:, 0] + bias_before * noise.heading_bias * trans
    trans_hat = (trans + std_t * z[:, 1]) * (1.0 + noise.scale_bias)
    rot2_hat = rot2 + std2 * z[:, 2] + (1.0 - bias_before) * noise.heading_bias * trans
    return rot1_hat, trans_hat, rot2_hat


def reference_plus_noise(poses: np.ndarray, noise: OdometryNoise, seed: int = 0) -> np.ndarray:
    """Drifting odometry from reference poses: noisy, biased increments chained from the first pose.

    Parameters
    ----------
    poses : ndarray, shape (N, 3, 3)
        Reference ``T_world_body`` poses.
    noise : OdometryNoise
        Error model (see its docstring).
    seed : int
        Seed of ``numpy.random.default_rng``; the same seed gives the same odometry.

    Returns
    -------
    ndarray, shape (N, 3, 3)
        Odometry poses ``T_odom_body`` with ``T_odom_body[0] == poses[0]``. With all noise
        parameters zero the reference is reproduced (to floating-point rounding).
    """
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (3, 3) or len(poses) == 0:
        raise ValueError(f"poses must have shape (N, 3, 3), got {poses.shape}")
    dx, dy, dtheta = se2_params(relative(poses[:-1], poses[1:])).T
    rot1_hat, trans_hat, rot2_hat = sample_motion_model(dx, dy, dtheta, noise, np.random.default_rng(seed))
    trans = np.hypot(dx, dy)
    zeros = np.zeros_like(trans)
    steps = se2(zeros, zeros, rot1_hat) @ se2(trans_hat, zeros, zeros) @ se2(zeros, zeros, rot2_hat)
    # a translation below min_translation keeps its true direction (rot1 = 0 would lose it)
    small = trans < noise.min_translation
    scale = trans_hat[small] / np.maximum(trans[small], np.finfo(float).tiny)
    steps[small, :2, 2] = np.stack([dx[small], dy[small]], 1) * scale[:, None]
    out = np.empty_like(poses)
    out[0] = poses[0]
    for k, step in enumerate(steps):
        out[k + 1] = out[k] @ step
    return out
