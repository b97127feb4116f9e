"""Local support of loop closures: does some nearby evidence agree with a loop before any solve?

A loop is judged with the odometry alone, which is sharp over a few steps and useless over many
(its covariance grows with every step):

- a *short* loop (its ends at most ``window`` nodes apart) is supported when it agrees with the
  odometry between its ends (``pcm.odometry_distances`` within the chi-square gate);
- a *long* loop is supported when another loop with both ends within ``window`` nodes of its own
  agrees with it (``pcm.pair_distances``, PCM's pairwise test on a short cycle: loop, a few
  odometry steps, the other loop back, a few steps).

Correct loops come in runs (a robot revisiting a place closes a loop at every step along it), so
nearly all of them have a neighbour that agrees; a wrong loop from a look-alike place rarely has
one. Measured on the benchmark graphs with 1000 random wrong loops (seed 0, window 20): 98.1 %
(manhattan) to 100 % (ring, ringCity) of the correct loops are supported, and 0.2 % (intel) to
7 % (manhattan) of the wrong ones; wrong loops planted in consistent groups support each other
(up to 69 %), which is why support only chooses the loops of the first solve
(``backend.staged``) and never decides alone.

``local_agreement`` runs the tests once; ``supported_within`` then says which loops keep their
support when only some loops may lend it (``backend.staged`` asks it of the loops that fit a
solution: a loop whose agreeing neighbours all miss has lost its support).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from loopgraph.backend.pcm import loop_discrepancies, odometry_distances, pair_distances
from loopgraph.backend.pose_graph import PoseGraph

__all__ = [
    "LocalAgreement",
    "neighbour_pairs",
    "local_agreement",
    "supported_within",
    "support_times",
    "local_support",
]


def neighbour_pairs(i: np.ndarray, j: np.ndarray, window: int) -> tuple[np.ndarray, np.ndarray]:
    """Every pair of loops whose starts and whose ends are at most ``window`` nodes apart.

    Parameters
    ----------
    i, j : ndarray, shape (L,), int
        Loop ends, ``i < j``.
    window : int
        Largest index distance of two neighbouring ends, >= 0.

    Returns
    -------
    a, b : ndarray, shape (K,), int
        Loop positions, each pair once (``a != b``).
    """
    order = np.lexsort((j, i))
    starts = i[order]
    first = np.arange(len(order)) + 1
    last = np.searchsorted(starts, starts + window, side="right")
    counts = last - first
    a_pos = np.repeat(np.arange(len(order)), counts)
    b_pos = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts) + np.repeat(first, counts)
    a, b = order[a_pos], order[b_pos]
    near = np.abs(j[a] - j[b]) <= window
    return a[near], b[near]


@dataclass(frozen=True)
class LocalAgreement:
    """What the odometry and the neighbouring loops say of each loop, before any solve.

    Attributes
    ----------
    a, b : ndarray, shape (K,), int
        Loop positions of each neighbouring pair (``neighbour_pairs``) that agrees, each pair once.
    short : ndarray, shape (L,), bool
        Loops whose ends are at most ``window`` nodes apart: judged by the odometry alone.
    odometry_agrees : ndarray, shape (L,), bool
        Short loops that agree with the odometry between their ends (False for the long ones).
    end : ndarray, shape (L,), int
        The larger end of each loop (when it arrives in time order).
    """

    a: np.ndarray
    b: np.ndarray
    short: np.ndarray
    odometry_agrees: np.ndarray
    end: np.ndarray


def local_agreement(graph: PoseGraph, window: int = 20, probability: float = 0.99) -> LocalAgreement:
    """The pairwise and odometry tests of local support (see the module docstring).

    Parameters
    ----------
    graph : PoseGraph
        With an odometry constraint ``k -> k+1`` for every node (``pcm.odometry_chain``).
    window : int
        Largest index distance [nodes] of a short loop's ends and of neighbouring loop ends.
    probability : float
        Chi-square probability of the gates, in (0, 1).

    Raises
    ------
    ValueError
        A broken odometry chain, ``window < 1`` or ``probability`` outside (0, 1).
    """
    if window < 1 or not 0.0 < probability < 1.0:
        raise ValueError(f"need window >= 1 and probability in (0, 1), got {window} and {probability}")
    loops = loop_discrepancies(graph)
    if len(loops.i) == 0:
        none = np.zeros(0, dtype=int)
        return LocalAgreement(none, none, none.astype(bool), none.astype(bool), none)
    gate = chi2.ppf(probability, graph.dim)
    a, b = neighbour_pairs(loops.i, loops.j, window)
    agree = pair_distances(loops, a, b) <= gate
    short = loops.j - loops.i <= window
    odometry_agrees = short & (odometry_distances(loops) <= gate)
    return LocalAgreement(a[agree], b[agree], short, odometry_agrees, loops.j)


def supported_within(agreement: LocalAgreement, members: np.ndarray) -> np.ndarray:
    """Which loops local evidence supports when only ``members`` may lend it.

    A short loop is supported when the odometry agrees with it (whatever ``members`` is); a long
    one when an agreeing neighbour is in ``members``. Agreement is symmetric, so the supported
    members keep their support when the unsupported ones leave.

    Parameters
    ----------
    agreement : LocalAgreement
        Of the graph's L loops.
    members : ndarray, shape (L,), bool
        The loops that may support their neighbours.

    Returns
    -------
    ndarray, shape (L,), bool
    """
    a, b = agreement.a, agreement.b
    neighboured = np.zeros(len(agreement.short), dtype=bool)
    neighboured[a[members[b]]] = True
    neighboured[b[members[a]]] = True
    return np.where(agreement.short, agreement.odometry_agrees, neighboured)


def support_times(graph: PoseGraph, window: int = 20, probability: float = 0.99) -> np.ndarray:
    """When each loop becomes supported in time order (see the module docstring).

    A short loop is judged when it arrives (its larger end); a long one when the first agreeing
    neighbour has arrived too. Only what is known by then is used: the odometry chain up to
    that node and the two loops.

    Parameters
    ----------
    graph, window, probability
        As for ``local_agreement`` (which raises the same errors).

    Returns
    -------
    ndarray, shape (L,), int
        In ``graph.loops`` order: the node after which the loop is supported, -1 if never.
    """
    agreement = local_agreement(graph, window, probability)
    a, b, end = agreement.a, agreement.b, agreement.end
    never = len(graph)
    times = np.full(len(end), never)
    both = np.maximum(end[a], end[b])
    np.minimum.at(times, a, both)
    np.minimum.at(times, b, both)
    times = np.where(agreement.short, np.where(agreement.odometry_agrees, end, never), times)
    return np.where(times < never, times, -1)


def local_support(graph: PoseGraph, window: int = 20, probability: float = 0.99) -> np.ndarray:
    """Which loops local evidence supports, shape (L,) bool (``support_times(...) >= 0``)."""
    every = np.ones(len(graph.loops), dtype=bool)
    return supported_within(local_agreement(graph, window, probability), every)
