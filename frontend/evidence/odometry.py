"""Evidence against a loop hypothesis from odometry: two frames far apart by odometry are not one place.

Not in the paper (seed 000 uses images only); a second, independent source that Dempster-Shafer
theory is made to fuse. Odometry drifts, so the distance it gives between the two frames of a
hypothesis is compared with a drift allowance that grows with the path driven between them,
``sigma = max(min_sigma, drift_rate * L)``. With ``g = exp(-(d / sigma)^2 / 2)`` the masses are

    m(notH) = weight (1 - g),   m(Theta) = 1 - m(notH),   m(H) = 0

odometry that agrees says nothing for ``H`` (a look-alike place can be near), odometry that
disagrees says ``notH``. A twin place of the synthetic world lies 15-28 m away from its copy
by odometry, 0.17-0.53 m per metre driven; true revisits are at most 0.06 m per metre off.

When the hypothesis measures a relative pose, its heading is compared with the odometry's in the
same way (``heading_gaps``): ``g`` is then the product of the position's and the heading's, with
``sigma_theta = max(min_heading_sigma, heading_rate * L)``. A heading bias makes the odometry's
heading error grow linearly with the path (the simulated odometry's bias is 0.0025-0.003 rad/m;
``laser-bayes``'s correct matches on the CARMEN logs drift by up to 0.0033 rad/m), so a linear
allowance is the right shape; a junction matched rotated by 90 deg after 130 m driven is 0.012
rad/m off.
"""

from __future__ import annotations

import numpy as np

from loopgraph.frontend.evidence.dempster_shafer import HYPOTHESIS_FRAME, NOT_H, MassFunction

__all__ = ["path_lengths", "odometry_mass", "cycle_gaps", "heading_gaps"]


def path_lengths(positions: np.ndarray) -> np.ndarray:
    """Distance driven from the first frame to each frame, shape (N,) [m].

    Parameters
    ----------
    positions : ndarray, shape (N, 2)
        Odometry positions [m].
    """
    positions = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    steps = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(steps)])


def odometry_mass(
    gap: float,
    path_length: float,
    drift_rate: float = 0.15,
    min_sigma: float = 1.0,
    weight: float = 1.0,
    heading_gap: float = 0.0,
    heading_rate: float = 0.0,
    min_heading_sigma: float = 0.2,
) -> MassFunction:
    """Masses over ``{H, notH}`` from the odometry distance between a hypothesis's two frames.

    Parameters
    ----------
    gap : float
        Odometry distance between the two frames [m].
    path_length : float
        Path driven between them [m].
    drift_rate : float
        Allowed odometry error per metre driven [m/m], > 0.
    min_sigma : float
        Smallest allowance [m], > 0.
    weight : float in [0, 1]
        Largest mass odometry may put on ``notH``.
    heading_gap : float
        Difference between the hypothesis's relative heading and the odometry's [rad].
    heading_rate : float
        Allowed heading error per metre driven [rad/m]; 0 ignores ``heading_gap``.
    min_heading_sigma : float
        Smallest heading allowance [rad], > 0.
    """
    if not (drift_rate > 0 and min_sigma > 0 and 0.0 <= weight <= 1.0):
        raise ValueError("drift_rate and min_sigma must be > 0 and weight in [0, 1]")
    if heading_rate < 0 or not min_heading_sigma > 0:
        raise ValueError("heading_rate must be >= 0 and min_heading_sigma > 0")
    sigma = max(min_sigma, drift_rate * abs(path_length))
    agree = float(np.exp(-0.5 * (gap / sigma) ** 2))
    if heading_rate > 0:
        sigma_theta = max(min_heading_sigma, heading_rate * abs(path_length))
        agree *= float(np.exp(-0.5 * (heading_gap / sigma_theta) ** 2))
    against = weight * (1.0 - agree)
    return MassFunction(HYPOTHESIS_FRAME, {frozenset({NOT_H}): against, HYPOTHESIS_FRAME: 1.0 - against})


def cycle_gaps(
    poses: np.ndarray, pairs: np.ndarray, relative: np.ndarray, k: int, others: np.ndarray
) -> np.ndarray:
    """Translation error [m] of the cycle that loop ``k`` closes with each of ``others`` through odometry.

    Two loops ``a = (q, m)`` and ``b = (q', m')`` with measured relative poses ``T_m_q`` and
    ``T_m'_q'`` can both hold only if going round ``m -> q -> q' -> m' -> m`` (loop a, odometry,
    loop b backwards, odometry) returns to the start: the translation of
    ``T_m_q T_q_q' T_m'_q'^-1 T_m'_m`` is that cycle's error. A near miss beside a true revisit
    (frames 211-221 all matched to frame 12 while the robot drives 3.5 m) fails it against the
    true loops next to it, which the end-to-end frame distance ``d_H`` of eq. 5 cannot see.

    Parameters
    ----------
    poses : ndarray, shape (N, 3, 3)
        Odometry poses ``T_odom_body`` per frame.
    pairs : ndarray, shape (K, 2), int
        ``(query, match)`` of every loop.
    relative : ndarray, shape (K, 3, 3)
        Each loop's measured ``T_match_query``.
    k : int
        The loop to check.
    others : ndarray, shape (J,), int
        Indices of the loops to check it against.

    Returns
    -------
    ndarray, shape (J,)
    """
    q, m = pairs[k]
    qb, mb = pairs[others, 0], pairs[others, 1]
    T_q_qb = np.linalg.inv(poses[q]) @ poses[qb]
    T_mb_m = np.linalg.inv(poses[mb]) @ poses[m]
    cycle = relative[k] @ T_q_qb @ np.linalg.inv(relative[others]) @ T_mb_m
    return np.hypot(cycle[:, 0, 2], cycle[:, 1, 2])


def heading_gaps(poses: np.ndarray, pairs: np.ndarray, relative: np.ndarray) -> np.ndarray:
    """Heading of each loop's ``T_match_query`` against the odometry's between its frames, shape (K,) [rad].

    Parameters
    ----------
    poses : ndarray, shape (N, 3, 3)
        Odometry poses ``T_odom_body``.
    pairs : ndarray, shape (K, 2), int
        ``(query, match)``.
    relative : ndarray, shape (K, 3, 3)
        Each loop's measured ``T_match_query``.

    Returns
    -------
    ndarray, shape (K,), in [0, pi]
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    by_odometry = np.linalg.inv(poses[pairs[:, 1]]) @ poses[pairs[:, 0]]
    difference = np.linalg.inv(by_odometry) @ np.asarray(relative, dtype=np.float64).reshape(-1, 3, 3)
    return np.abs(np.arctan2(difference[:, 1, 0], difference[:, 0, 0]))
