"""Two-level Markov inference over submaps and topological nodes (section 5, eqs. 11-22).

Submap level (eqs. 17-18, 22): a shift report ``sh`` moves belief from submap ``j`` to ``j + 1``
with probability ``gamma`` and keeps it with ``1 - gamma`` (the last submap is followed by the
first); without a report the belief stays. The update multiplies by the observation likelihood
of eq. 9 and normalises.

Node level (eqs. 14-16, 19-21): the odometry distance ``v`` becomes ``u = round(v / phi_node)``
nodes (eq. 20); node ``j`` moves to node ``i`` with weight ``exp(-(u - (i - j))^2 / sigma_t^2)``
(eq. 21). Nodes carry no appearance (eq. 15: ``p(z | T) = c``), so the node posterior is the
predicted node belief times the posterior of each node's submap (eqs. 11-13).

All functions are pure and work on arrays indexed by the *eligible* submaps / nodes in map order;
``inference_step`` composes them into one step of the whole inference (``Inference``, its state).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Inference",
    "combine_levels",
    "entropy",
    "inference_step",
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


@dataclass(frozen=True)
class Inference:
    """The two-level inference between two scans.

    Attributes
    ----------
    tracking : bool
        Whether an inference runs (its beliefs below mean something).
    steps : int
        Steps since it started.
    conflicts : int
        Consecutive steps whose best submap had a likelihood below the conflict threshold.
    travel : float
        Distance driven [m] not yet turned into node steps (eq. 20).
    submap_belief, node_belief : ndarray, shape (m,) and (n,)
        Posteriors over the eligible submaps and nodes.
    """

    tracking: bool = False
    steps: int = 0
    conflicts: int = 0
    travel: float = 0.0
    submap_belief: np.ndarray = field(default_factory=lambda: np.zeros(0))
    node_belief: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _grown(belief: np.ndarray, size: int) -> np.ndarray:
    """``belief`` cut or padded with zeros to ``size`` (submaps and nodes join the map)."""
    if len(belief) >= size:
        return belief[:size]
    return np.concatenate([belief, np.zeros(size - len(belief))])


def inference_step(
    state: Inference,
    log_lik: np.ndarray,
    node_submap: np.ndarray,
    shifted: bool,
    travel: float,
    *,
    gamma: float,
    epsilon: float,
    node_length: float,
    sigma_nodes: float,
) -> Inference:
    """One step of the two-level inference, or its start from uniform priors when none runs.

    Parameters
    ----------
    state : Inference
    log_lik : ndarray, shape (m,)
        Log observation likelihood of each eligible submap (eq. 9, or its density form).
    node_submap : ndarray, shape (n,), int
        Submap of each eligible node.
    shifted : bool
        A submap shift was reported (eq. 17).
    travel : float
        Distance driven since the last scan [m].
    gamma, epsilon, node_length, sigma_nodes
        The shift probability, the uniform mixture weight, the node length [m] and eq. 21's
        sigma (``LaserBayesConfig``).

    Returns
    -------
    Inference
        Tracking, one step further, its conflicts unchanged.
    """
    m, n = len(log_lik), len(node_submap)
    lik = np.exp(log_lik - log_lik.max()) if np.isfinite(log_lik.max()) else np.ones(m)
    if not state.tracking:
        state = Inference(tracking=True)
        submap_prior = np.full(m, 1.0 / m)
        node_prior = np.full(n, 1.0 / n)
        left = 0.0
    else:
        submap_prior = shift_prediction(
            mix_uniform(normalise(_grown(state.submap_belief, m)), epsilon), gamma, shifted
        )
        left = state.travel + travel
        u = node_steps(left, node_length)
        node_prior = normalise(_grown(state.node_belief, n))
        if u != 0:
            node_prior = node_prediction(node_prior, u, sigma_nodes)
            left -= u * node_length
        node_prior = mix_uniform(normalise(node_prior), epsilon)
    submap_belief = submap_update(submap_prior, lik)
    node_belief = combine_levels(node_prior, submap_belief, node_submap)
    return dataclasses.replace(state, steps=state.steps + 1, travel=left, submap_belief=submap_belief,
                               node_belief=node_belief)  # fmt: skip
