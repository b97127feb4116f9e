"""Two-level Markov inference over submaps and topological nodes (section 5, eqs. 11-22).

Submap level (eqs. 17-18, 22): a shift report ``sh`` moves belief from submap ``j`` to ``j + 1``
with probability ``gamma`` and keeps it with ``1 - gamma`` (the last submap is followed by the
first); without a report the belief stays. The update multiplies by the observation likelihood
of eq. 9 and normalises.

Node level (eqs. 14-16, 19-21): the odometry distance ``v`` becomes ``u = round(v / phi_node)``
nodes (eq. 20); node ``j`` moves to node ``i`` with weight ``exp(-(u - (i - j))^2 / sigma_t^2)``
(eq. 21). Nodes carry no appearance (eq. 15: ``p(z | T) = c``), so the node posterior is the
predicted node belief times the posterior of each node's submap (eqs. 11-13).

All functions are pure and work on arrays indexed by the *eligible* submaps / nodes in map order.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "combine_levels",
    "entropy",
    "mix_uniform",
    "node_prediction",
    "node_steps",
    "normalise",
    "shift_prediction",
    "submap_update",
]


def normalise(p: np.ndarray) -> np.ndarray:
    """``p / sum(p)``; uniform when the sum is not positive, shape (n,)."""
    p = np.asarray(p, dtype=np.float64)
    total = p.sum()
    if len(p) == 0:
        return p
    return p / total if total > 0 and np.isfinite(total) else np.full(len(p), 1.0 / len(p))


def mix_uniform(p: np.ndarray, epsilon: float) -> np.ndarray:
    """``(1 - epsilon) p + epsilon / n``: keeps every state reachable, shape (n,)."""
    p = np.asarray(p, dtype=np.float64)
    return p if len(p) == 0 else (1.0 - epsilon) * p + epsilon / len(p)


def entropy(p: np.ndarray) -> float:
    """Shannon entropy [nats] of a distribution, shape (n,)."""
    p = np.asarray(p, dtype=np.float64)
    p = p[p > 0]
    return float(-(p * np.log(p)).sum())


def shift_prediction(belief: np.ndarray, gamma: float, shifted: bool) -> np.ndarray:
    """Submap prior of eq. 18 with the shift model of eq. 22.

    Parameters
    ----------
    belief : ndarray, shape (m,)
        ``p(Y_{t-1} | Z_{t-1})`` over submaps in map order.
    gamma : float
        Probability that a reported shift is real.
    shifted : bool
        Whether the segmentation reported a shift ``sh_{t-1}``.

    Returns
    -------
    ndarray, shape (m,)
        ``p(Y_t | Z_{t-1}, sh_{t-1})``; from the last submap a shift leads to the first.
    """
    b = np.asarray(belief, dtype=np.float64)
    if not shifted or len(b) == 0:
        return b.copy()
    return (1.0 - gamma) * b + gamma * np.roll(b, 1)


def submap_update(prior: np.ndarray, likelihood: np.ndarray) -> np.ndarray:
    """Submap posterior of eq. 17: ``p(z_t | Y) p(Y | Z_{t-1}, sh)`` normalised, shape (m,)."""
    return normalise(np.asarray(prior) * np.asarray(likelihood))


def node_steps(distance: float, node_length: float) -> int:
    """Nodes travelled, ``u = [v / phi_node]`` (eq. 20)."""
    return int(np.rint(distance / node_length))


def node_prediction(belief: np.ndarray, steps: int, sigma: float, band: int = 3) -> np.ndarray:
    """Node prior of eq. 16 with the transition of eq. 21.

    Parameters
    ----------
    belief : ndarray, shape (n,)
        ``p(T_{t-1} | Z_{t-1})`` over nodes in map order.
    steps : int
        ``u_{t-1}`` of eq. 20.
    sigma : float
        ``sigma_t`` of eq. 21 [nodes].
    band : int
        Transitions further than ``band`` nodes from ``u`` are dropped (their weight is below
        ``exp(-band^2 / sigma^2)``).

    Returns
    -------
    ndarray, shape (n,)
        Unnormalised; mass moved past the last node is lost (the vehicle left the mapped part).
    """
    b = np.asarray(belief, dtype=np.float64)
    n = len(b)
    out = np.zeros(n)
    offsets = np.arange(steps - band, steps + band + 1)
    weights = np.exp(-((steps - offsets) ** 2) / sigma**2)
    weights /= weights.sum()
    for delta, w in zip(offsets, weights, strict=True):
        if delta >= 0:
            if delta < n:
                out[delta:] += w * b[: n - delta]
        elif -delta < n:
            out[:delta] += w * b[-delta:]
    return out


def combine_levels(
    node_prior: np.ndarray, submap_posterior: np.ndarray, node_submap: np.ndarray
) -> np.ndarray:
    """Node posterior of eq. 13: ``sum_j nu(T, Y^j) p(T | ...) p(Y^j | ...)`` normalised.

    Parameters
    ----------
    node_prior : ndarray, shape (n,)
        Predicted node belief (eq. 16; eq. 15 makes the node likelihood a constant).
    submap_posterior : ndarray, shape (m,)
        Submap posterior (eq. 17).
    node_submap : ndarray, shape (n,), int
        Index into ``submap_posterior`` of the submap holding each node (eq. 12's ``nu``).

    Returns
    -------
    ndarray, shape (n,)
        When the product vanishes everywhere, each submap's mass spread evenly over its nodes.
    """
    node_submap = np.asarray(node_submap, dtype=np.intp)
    sub = np.asarray(submap_posterior, dtype=np.float64)[node_submap]
    post = np.asarray(node_prior, dtype=np.float64) * sub
    if post.sum() > 0:
        return post / post.sum()
    per_submap = np.bincount(node_submap, minlength=len(submap_posterior))
    return normalise(sub / np.maximum(per_submap[node_submap], 1))
