"""A constant odometry heading bias, estimated from the loops and taken out of the odometry.

Wheel odometry turns by a roughly constant ``b`` rad per metre travelled (unequal wheel radii;
the ``reference+noise`` model of ``frontend.datasets.odometry_noise`` draws ``b = 0.003``, the
synthetic world 0.0025). Over a loop of path length ``L`` that is a heading error ``b L``: on
Freiburg 079 (422 m) 1.37 rad, where the heading random walk of the motion model states 0.45 rad,
so least squares cannot fit the long loops and ``staged`` gates them out. A pose-only graph
cannot hold a shared constant, so ``b`` is estimated before the solve and the odometry corrected:

1. **Heading residual of each loop at the odometry.** For a loop ``T_i_j`` the odometry's
   relative heading minus the loop's is ``r = b (s_j - s_i) + e`` (``s`` the odometry's
   travelled distance; headings compose additively in SE(2)), with ``e`` zero-mean of variance
   the sum of the odometry increments' heading variances between ``i`` and ``j`` (the motion
   model with ``heading_bias_alphas``, no drift term) plus the loop's
   own heading variance: linear in ``b``, no solve needed. Loops whose spans overlap share that
   random walk, so the residuals' covariance is full (``(L, L)``).
2. **Robust estimate.** Wrong loops give heading residuals anywhere in ``[-pi, pi]``, so ``b``
   minimises the truncated least-squares cost ``sum_l min(r_l(b)^2 / v_l, g) + (b / sigma_p)^2``
   (``g = chi2.ppf(p, 1)``, ``v_l`` each residual's variance, ``sigma_p`` the bias's weak prior)
   on a grid of ``b``, refined by generalised least squares with the full covariance ``C`` on the
   loops that fit (until that set no longer changes). Its standard deviation is
   ``(L^T C^-1 L + 1 / sigma_p^2)^(-1/2)``: treating the loops as independent would state it
   several times too small where many loops close over the same stretch of odometry.
3. **Correction.** Each increment ``Rot(rot1) Trans(t) Rot(rot2)`` becomes
   ``Rot(rot1 - b t / 2) Trans(t) Rot(rot2 - b t / 2)``, half of the bias before the
   translation and half after, as the repository's sampler applies it; the corrected increments
   are chained from the first pose.
4. **Its uncertainty in the covariance.** The estimate's error ``db`` is still a constant: over a
   path of length ``P`` it gives a heading error of variance ``sigma_b^2 P^2``. As in
   ``backend.odometry_covariance``'s drift term it enters as a heading random walk, here over the
   run's whole path ``S`` (heading variance ``sigma_b^2 S t`` per increment), which bounds
   ``sigma_b^2 P^2`` on every sub-path. It replaces the drift term (which stood for the bias).

Why outside the graph, measured (``scripts/measure_bias_factor_cost.py``, Freiburg 079's 4790
odometry factors): a ``gtsam.CustomFactor`` holding ``b`` in every odometry factor costs 0.18 s per
linearisation against 0.021 s for ``BetweenFactorPose2``, and one iteration of gtsam's C++
Levenberg--Marquardt 18.3 s against 0.125 s, where ``staged`` solves the graph several times; the
estimate here takes about 0.1 s (docs/benchmarks/robust.md, "Odometry heading bias"). It also
corrects the initial guess that ``staged``'s first DCS solve judges the loops at, which a bias
variable starting at 0 would not.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from loopgraph.backend.config import BackendConfig
from loopgraph.backend.odometry_covariance import odometry_noise
from loopgraph.backend.pose_graph import Constraint
from loopgraph.frontend.geometry import relative, se2, se2_params, wrap_angle

__all__ = [
    "HeadingBias",
    "correct_heading_bias",
    "debiased_odometry",
    "estimate_heading_bias",
    "path_lengths",
]

GRID_POINTS = 2001
"""Grid of the robust search over ``b``, spanning +-``GRID_SPAN`` prior sigmas."""
GRID_SPAN = 5.0
REFINE_ROUNDS = 10
"""Largest number of weighted least-squares refinements after the grid search."""


@dataclass(frozen=True)
class HeadingBias:
    """An estimate of the odometry's heading bias.

    Attributes
    ----------
    bias : float
        ``b`` [rad/m]: the odometry turns by ``b`` per metre travelled more than the robot did.
    sigma : float
        Standard deviation of the estimate [rad/m].
    inliers : ndarray, shape (L,), bool
        The loops whose heading residual fits ``b`` (gate ``chi2.ppf(p, 1)``).
    path_length : float
        The odometry's whole travelled distance [m].
    """

    bias: float
    sigma: float
    inliers: np.ndarray
    path_length: float


def path_lengths(odometry: np.ndarray) -> np.ndarray:
    """Travelled distance of the SE(2) odometry at each pose, from 0 at the first [m], shape (N,)."""
    steps = se2_params(relative(odometry[:-1], odometry[1:]))
    return np.concatenate([[0.0], np.cumsum(np.hypot(steps[:, 0], steps[:, 1]))])


def correct_heading_bias(odometry: np.ndarray, bias: float) -> np.ndarray:
    """The odometry with each increment's rotation less ``bias`` times its translation.

    Parameters
    ----------
    odometry : ndarray, shape (N, 3, 3)
        SE(2) odometry ``T_odom_body``.
    bias : float
        ``b`` [rad/m]; half is taken off before the increment's translation, half after.

    Returns
    -------
    ndarray, shape (N, 3, 3)
        Corrected poses chained from ``odometry[0]``; ``bias = 0`` returns a copy of ``odometry``.
    """
    odometry = np.asarray(odometry, dtype=np.float64)
    if bias == 0.0 or len(odometry) < 2:
        return odometry.copy()
    steps = relative(odometry[:-1], odometry[1:])
    half = -0.5 * bias * np.hypot(steps[:, 0, 2], steps[:, 1, 2])
    zeros = np.zeros_like(half)
    turn = se2(zeros, zeros, half)
    steps = turn @ steps @ turn
    out = np.empty_like(odometry)
    out[0] = odometry[0]
    for k, step in enumerate(steps):
        out[k + 1] = out[k] @ step
    return out


def _loop_terms(odometry: np.ndarray, heading_variances: np.ndarray,
                loops: tuple[Constraint, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Per loop: heading residual at the odometry [rad] and signed path length ``s_j - s_i`` [m],
    each shape (L,), and the residuals' covariance without the bias [rad^2], shape (L, L): two
    loops share the heading random walk of the odometry their spans have in common."""
    s = path_lengths(odometry)
    walk = np.concatenate([[0.0], np.cumsum(heading_variances)])
    i = np.array([c.i for c in loops], dtype=int)
    j = np.array([c.j for c in loops], dtype=int)
    theta = se2_params(odometry)[:, 2]
    measured = np.array([se2_params(c.T_i_j)[2] for c in loops])
    residual = wrap_angle(theta[j] - theta[i] - measured)
    lo, hi, sign = np.minimum(i, j), np.maximum(i, j), np.sign(j - i)
    shared = walk[np.minimum.outer(hi, hi)] - walk[np.maximum.outer(lo, lo)]
    cov = np.outer(sign, sign) * np.maximum(shared, 0.0)
    cov[np.diag_indices_from(cov)] += [np.linalg.inv(c.information)[2, 2] for c in loops]
    return residual, s[j] - s[i], cov


def estimate_heading_bias(
    odometry: np.ndarray,
    heading_variances: np.ndarray,
    loops: tuple[Constraint, ...],
    prior_sigma: float,
    inlier_probability: float = 0.99,
) -> HeadingBias:
    """The heading bias the loops agree on, robust to wrong loops (module docstring, steps 1-2).

    Parameters
    ----------
    odometry : ndarray, shape (N, 3, 3)
        SE(2) odometry ``T_odom_body``.
    heading_variances : ndarray, shape (N - 1,)
        Heading variance of each odometry increment without any bias term [rad^2].
    loops : tuple of Constraint
        Loop constraints (``T_i_j`` between nodes ``i`` and ``j`` of the odometry).
    prior_sigma : float
        Standard deviation of the bias's zero-mean prior [rad/m], > 0.
    inlier_probability : float
        Chi-square probability of the 1-dof heading gate.

    Returns
    -------
    HeadingBias
        Without loops: the prior (``bias`` 0, ``sigma`` ``prior_sigma``).
    """
    total = float(path_lengths(odometry)[-1]) if len(odometry) > 1 else 0.0
    if not loops:
        return HeadingBias(0.0, float(prior_sigma), np.zeros(0, dtype=bool), total)
    residual, length, cov = _loop_terms(odometry, np.asarray(heading_variances, dtype=np.float64), loops)
    var = np.diag(cov)
    gate = float(chi2.ppf(inlier_probability, 1))
    prior_info = 1.0 / prior_sigma**2
    grid = np.linspace(-GRID_SPAN * prior_sigma, GRID_SPAN * prior_sigma, GRID_POINTS)
    r2 = wrap_angle(residual[None, :] - grid[:, None] * length[None, :]) ** 2 / var[None, :]
    cost = np.minimum(r2, gate).sum(axis=1) + grid**2 * prior_info
    bias, info = float(grid[np.argmin(cost)]), prior_info
    inliers = None
    for _ in range(REFINE_ROUNDS):
        fit = wrap_angle(residual - bias * length) ** 2 / var <= gate
        if inliers is not None and np.array_equal(fit, inliers):
            break
        inliers = fit
        # generalised least squares on the loops that fit, the residual unwrapped next to the
        # current estimate so that it is linear in b
        unwrapped = (bias * length + wrap_angle(residual - bias * length))[inliers]
        weighted = np.linalg.solve(cov[np.ix_(inliers, inliers)], length[inliers])
        info = float(weighted @ length[inliers]) + prior_info
        bias = float(weighted @ unwrapped) / info
    return HeadingBias(bias, float(1.0 / np.sqrt(info)), inliers, total)


def debiased_odometry(
    odometry: np.ndarray, loops: tuple[Constraint, ...], config: BackendConfig
) -> tuple[np.ndarray, np.ndarray, HeadingBias]:
    """The odometry corrected by the heading bias its loops agree on, and the noise to state for it.

    Parameters
    ----------
    odometry : ndarray, shape (N, 3, 3)
        SE(2) odometry ``T_odom_body``.
    loops : tuple of Constraint
        The loop constraints the pose graph will hold.
    config : BackendConfig
        ``odometry_noise = "motion"``; ``heading_bias_prior``, ``heading_bias_alphas`` (the
        random walk of step 1) and ``inlier_probability``.

    Returns
    -------
    corrected : ndarray, shape (N, 3, 3)
        ``correct_heading_bias`` of the estimate.
    noise : ndarray, shape (N - 1, 3, 3)
        Each corrected increment's covariance: the motion model with the estimate's uncertainty
        as the heading drift term over the whole path (module docstring, step 4).
    estimate : HeadingBias
    """
    walk = dataclasses.replace(
        config,
        odometry_alphas=config.heading_bias_alphas,
        odometry_heading_drift=0.0,
        odometry_drift_length=0.0,
    )
    heading_variances = odometry_noise(odometry, walk)[:, 2, 2]
    estimate = estimate_heading_bias(
        odometry, heading_variances, loops, config.heading_bias_prior, config.inlier_probability
    )
    corrected = correct_heading_bias(odometry, estimate.bias)
    folded = dataclasses.replace(
        config, odometry_heading_drift=estimate.sigma, odometry_drift_length=estimate.path_length
    )
    return corrected, odometry_noise(corrected, folded), estimate
