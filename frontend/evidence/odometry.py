"""Evidence against a loop hypothesis from odometry: two frames far apart by odometry are not one place.

Not in the paper (seed 000 uses images only); a second, independent source that Dempster-Shafer
theory is made to fuse. Odometry drifts, so the distance it gives between the two frames of a
hypothesis is compared with a drift allowance that grows with the path driven between them,
``sigma = max(min_sigma, drift_rate * L)``. With ``g = exp(-(d / sigma)^2 / 2)`` the masses are

    m(notH) = weight (1 - g),   m(Theta) = 1 - m(notH),   m(H) = 0

odometry that agrees says nothing for ``H`` (a look-alike place can be near), odometry that
disagrees says ``notH``. A twin place of the synthetic world lies 15-28 m away from its copy
by odometry, 0.17-0.53 m per metre driven; true revisits are at most 0.06 m per metre off.
"""

from __future__ import annotations

import numpy as np

from loopgraph.frontend.evidence.dempster_shafer import HYPOTHESIS_FRAME, NOT_H, MassFunction

__all__ = ["path_lengths", "odometry_mass", "cycle_gaps"]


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
    gap: float, path_length: float, drift_rate: float = 0.15, min_sigma: float = 1.0, weight: float = 1.0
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
    """
    if not (drift_rate > 0 and min_sigma > 0 and 0.0 <= weight <= 1.0):
        raise ValueError("drift_rate and min_sigma must be > 0 and weight in [0, 1]")
    sigma = max(min_sigma, drift_rate * abs(path_length))
    against = weight * (1.0 - float(np.exp(-0.5 * (gap / sigma) ** 2)))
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
