"""Pairwise consistency maximisation (PCM, Mangelson et al. 2018): keep the largest set of loops
that agree with each other and with odometry. Pure numpy / networkx; no gtsam.

Pairwise test
-------------
Odometry poses ``T`` are dead-reckoned from the odometry chain (``k -> k+1`` constraints). A loop
``a`` (``i < j``, measurement ``Z``) disagrees with odometry by ``D_a = T_j Z^-1 T_i^-1``, a
world-frame (left) perturbation. Two correct loops disagree only by the odometry noise on the
part of the trajectory that one loop spans and the other does not, so the pair error is
``e = Log(D_a^-1 D_b)`` and, to first order, its covariance is

    Sigma = C(sym. difference of [i_a, j_a) and [i_b, j_b)) + A_a S_a A_a^T + A_b S_b A_b^T

with ``C`` the world-frame covariance of the odometry chain (cumulative sums of
``Ad(T_{k+1}) S_k Ad(T_{k+1})^T`` over the steps, ``S_k`` the step covariance) and
``A = Ad(T_j)`` carrying the loop covariance ``S`` into the world frame. The transport of the
second chain by the (possibly large) drift is left out; the pair is consistent when
``e^T Sigma^-1 e <= chi2.ppf(probability, d)``.

Maximum clique
--------------
Up to ``EXACT_LIMIT`` loops the clique is exact (``networkx.max_weight_clique``). Beyond, a
greedy heuristic on the boolean adjacency matrix (as the heuristic of Pattabiraman et al. 2015
used by PCM): from each of the ``starts`` highest-degree loops, repeatedly add the candidate
with the most neighbours among the remaining candidates; the largest clique found wins.
"""

from __future__ import annotations

from dataclasses import dataclass

import networkx as nx
import numpy as np
from scipy.stats import chi2

from loopgraph.backend.pose_graph import PoseGraph
from loopgraph.frontend.geometry import inverse, se2_log, se3_log

__all__ = [
    "EXACT_LIMIT",
    "LoopDiscrepancies",
    "odometry_chain",
    "loop_discrepancies",
    "world_discrepancies",
    "pair_distances",
    "odometry_distances",
    "pairwise_consistency",
    "maximum_clique",
    "pcm_inliers",
]

EXACT_LIMIT = 200
"""Largest number of loops whose maximum clique is found exactly."""

_CHUNK_VALUES = 18_000_000  # matrix entries per batch of pairs: bounds the memory of the pairwise test


def _adjoint(T: np.ndarray) -> np.ndarray:
    """Adjoint maps, (N, 3, 3) of SE(2) ``(x, y, theta)`` or (N, 6, 6) of SE(3) ``(rot, trans)``."""
    if T.shape[-1] == 3:
        A = np.zeros(T.shape)
        A[:, :2, :2] = T[:, :2, :2]
        A[:, 0, 2], A[:, 1, 2], A[:, 2, 2] = T[:, 1, 2], -T[:, 0, 2], 1.0
        return A
    R, t = T[:, :3, :3], T[:, :3, 3]
    hat = np.zeros(R.shape)
    hat[:, 0, 1], hat[:, 0, 2], hat[:, 1, 2] = -t[:, 2], t[:, 1], -t[:, 0]
    hat -= np.transpose(hat, (0, 2, 1))
    A = np.zeros((len(T), 6, 6))
    A[:, :3, :3], A[:, 3:, 3:], A[:, 3:, :3] = R, R, hat @ R
    return A


def odometry_chain(graph: PoseGraph) -> tuple[np.ndarray, np.ndarray]:
    """Dead-reckoned poses and the step covariances of the odometry chain.

    Returns
    -------
    poses : ndarray, shape (N, 3, 3) or (N, 4, 4)
        ``T_world_node`` composed from node 0 (at its initial pose) along the odometry.
    step_cov : ndarray, shape (N - 1, d, d)
        Covariance of odometry step k (k -> k+1) in tangent coordinates.

    Raises
    ------
    ValueError
        When some step ``k -> k+1`` has no odometry constraint.
    """
    n, dim = len(graph), graph.dim
    odometry = [c for c in graph.constraints if c.kind == "odometry" and abs(c.i - c.j) == 1]
    k = np.array([min(c.i, c.j) for c in odometry], dtype=int)
    missing = sorted(set(range(n - 1)) - set(k.tolist()))
    if missing:
        raise ValueError(
            f"PCM needs an odometry constraint k -> k+1 for every node; missing at k = {missing[:5]}"
        )
    if n < 2:
        return graph.poses[:1].copy(), np.zeros((0, dim, dim))
    T = np.stack([c.T_i_j for c in odometry])
    covs = np.linalg.inv(np.stack([c.information for c in odometry]))
    backward = np.array([c.i > c.j for c in odometry])
    if backward.any():  # j = i - 1: invert the step and carry its noise across
        A = _adjoint(T[backward])
        T[backward], covs[backward] = inverse(T[backward]), A @ covs[backward] @ np.transpose(A, (0, 2, 1))
    last = len(k) - 1 - np.unique(k[::-1], return_index=True)[1]  # a repeated step: its last constraint
    steps, step_cov = T[last], covs[last]
    poses = [graph.poses[0]]
    for step in steps:
        poses.append(poses[-1] @ step)
    return np.stack(poses), step_cov.reshape(max(n - 1, 0), dim, dim)


def world_discrepancies(graph: PoseGraph, poses: np.ndarray):
    """Per loop at ``poses``: start and end ``i < j`` (shape (L,) each; a loop stated the other
    way round is inverted), world-frame discrepancy ``D = T_j Z^-1 T_i^-1`` (L, 3, 3) or (L, 4, 4),
    identity for a loop that fits, and world-frame loop covariance ``W`` (L, d, d)."""
    loops = graph.loops
    ends = np.array([(c.i, c.j) for c in loops], dtype=int).reshape(-1, 2)
    i, j, flipped = ends.min(1), ends.max(1), ends[:, 0] > ends[:, 1]
    Z = np.stack([c.T_i_j for c in loops])
    S = np.linalg.inv(np.stack([c.information for c in loops]))
    if flipped.any():
        A = _adjoint(Z[flipped])
        Z[flipped], S[flipped] = inverse(Z[flipped]), A @ S[flipped] @ np.transpose(A, (0, 2, 1))
    D = poses[j] @ inverse(Z) @ inverse(poses[i])
    A_j = _adjoint(poses[j])
    return i, j, D, A_j @ S @ np.transpose(A_j, (0, 2, 1))


@dataclass(frozen=True)
class LoopDiscrepancies:
    """Each loop's disagreement with the dead-reckoned odometry, what the pairwise test needs.

    Attributes
    ----------
    i, j : ndarray, shape (L,), int
        Loop ends, ``i < j`` (a loop stated the other way round is inverted).
    D : ndarray, shape (L, 3, 3) or (L, 4, 4)
        World-frame discrepancy ``T_j Z^-1 T_i^-1`` (identity for a loop that agrees).
    W : ndarray, shape (L, d, d)
        World-frame covariance of each loop's measurement.
    C : ndarray, shape (N, d, d)
        Cumulative world-frame covariance of the odometry chain from node 0 to node k.
    """

    i: np.ndarray
    j: np.ndarray
    D: np.ndarray
    W: np.ndarray
    C: np.ndarray


def loop_discrepancies(graph: PoseGraph) -> LoopDiscrepancies:
    """``LoopDiscrepancies`` of a graph with a complete odometry chain (``odometry_chain``)."""
    poses, step_cov = odometry_chain(graph)
    A = _adjoint(poses[1:])
    world_steps = A @ step_cov @ np.transpose(A, (0, 2, 1))
    C = np.concatenate([np.zeros((1, graph.dim, graph.dim)), np.cumsum(world_steps, 0)])
    if not graph.loops:
        none = np.zeros(0, dtype=int)
        return LoopDiscrepancies(none, none, np.zeros((0, *poses.shape[1:])), np.zeros((0, *C.shape[1:])), C)
    return LoopDiscrepancies(*world_discrepancies(graph, poses), C)


def pair_distances(loops: LoopDiscrepancies, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distance of each loop pair ``(a[k], b[k])``'s disagreement, shape (K,)."""
    i, j, C = loops.i, loops.j, loops.C
    log = se2_log if C.shape[-1] == 3 else se3_log
    e = log(inverse(loops.D[a]) @ loops.D[b])
    lo, hi = np.maximum(i[a], i[b]), np.minimum(j[a], j[b])
    overlap = np.where((lo < hi)[:, None, None], C[np.maximum(hi, lo)] - C[np.minimum(hi, lo)], 0.0)
    cov = (C[j[a]] - C[i[a]]) + (C[j[b]] - C[i[b]]) - 2.0 * overlap + loops.W[a] + loops.W[b]
    return np.einsum("ki,ki->k", e, np.linalg.solve(cov, e[..., None])[..., 0])


def odometry_distances(loops: LoopDiscrepancies) -> np.ndarray:
    """Squared Mahalanobis distance of each loop's disagreement with the odometry alone, shape (L,).

    The covariance is the chain's between the loop's ends plus the loop's own: small for a loop
    that spans few odometry steps, which odometry then confirms or refutes by itself.
    """
    log = se2_log if loops.C.shape[-1] == 3 else se3_log
    e = log(loops.D)
    cov = loops.C[loops.j] - loops.C[loops.i] + loops.W
    return np.einsum("ki,ki->k", e, np.linalg.solve(cov, e[..., None])[..., 0])


def pairwise_consistency(graph: PoseGraph, probability: float = 0.99) -> np.ndarray:
    """Boolean adjacency of pairwise-consistent loops.

    Parameters
    ----------
    graph : PoseGraph
        With a complete odometry chain; its loops in ``graph.loops`` order.
    probability : float
        Chi-square probability of the pairwise gate, in (0, 1).

    Returns
    -------
    ndarray, shape (L, L), bool
        Symmetric; the diagonal is False.
    """
    if not 0.0 < probability < 1.0:
        raise ValueError(f"probability must be in (0, 1), got {probability}")
    n_loops = len(graph.loops)
    adjacency = np.zeros((n_loops, n_loops), dtype=bool)
    if n_loops < 2:
        odometry_chain(graph)  # the same error for a broken chain as with loops
        return adjacency
    loops = loop_discrepancies(graph)
    gate = chi2.ppf(probability, graph.dim)
    a_all, b_all = np.triu_indices(n_loops, 1)
    chunk = _CHUNK_VALUES // graph.dim**2
    for start in range(0, len(a_all), chunk):
        a, b = a_all[start : start + chunk], b_all[start : start + chunk]
        ok = pair_distances(loops, a, b) <= gate
        adjacency[a[ok], b[ok]] = True
    return adjacency | adjacency.T


def _greedy_clique(adjacency: np.ndarray, starts: int) -> list[int]:
    A = adjacency.astype(np.int32)
    degree = A.sum(1)
    best: list[int] = []
    for v in np.argsort(-degree, kind="stable")[:starts]:
        if degree[v] + 1 <= len(best):
            break
        clique, cand = [int(v)], adjacency[v].copy()
        inner = A[:, cand].sum(1)  # neighbours of each loop among the candidates
        while cand.any():
            idx = np.flatnonzero(cand)
            u = int(idx[np.argmax(inner[idx])])
            clique.append(u)
            dropped = cand & ~adjacency[u]
            dropped[u] = True
            cand &= ~dropped
            inner -= A[:, dropped].sum(1)
        if len(clique) > len(best):
            best = clique
    return sorted(best)


def maximum_clique(adjacency: np.ndarray, starts: int = 30) -> np.ndarray:
    """Loops in a maximum clique of the consistency graph (exact up to ``EXACT_LIMIT`` loops).

    Parameters
    ----------
    adjacency : ndarray, shape (L, L), bool
        Symmetric consistency graph.
    starts : int
        Start loops of the greedy heuristic for larger graphs.

    Returns
    -------
    ndarray, shape (L,), bool
        Membership; ties in the exact search go to networkx's first clique found.
    """
    n = len(adjacency)
    keep = np.zeros(n, dtype=bool)
    if n == 0:
        return keep
    if n <= EXACT_LIMIT:
        graph = nx.from_numpy_array(adjacency.astype(np.uint8))
        clique, _ = nx.max_weight_clique(graph, weight=None)
        keep[list(clique)] = True
        return keep
    keep[_greedy_clique(adjacency, starts)] = True
    return keep


def pcm_inliers(graph: PoseGraph, probability: float = 0.99) -> np.ndarray:
    """PCM's decision: which loops (``graph.loops`` order) lie in the maximum consistent set.

    Returns
    -------
    ndarray, shape (L,), bool
    """
    return maximum_clique(pairwise_consistency(graph, probability))
