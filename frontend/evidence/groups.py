"""Group selection among decided loop hypotheses: of two sets that cannot both hold, keep the larger.

Neighbour evidence (eqs. 5-7 of seed 000, with the odometry cycle test of ``ds_filter``) decides
each hypothesis from the hypotheses around it. When a revisit is proposed twice over the same
stretch, once right and once shifted by a few metres (the robot entering a revisited corridor:
queries matched consistently 5 m short), each set agrees with itself and disagrees with the
other, the two are about as large inside the ``d_th`` window, and both can pass. Not in the
paper; the front-end form of what pairwise consistency maximisation does in the back end:

1. the decided hypotheses are linked when they are neighbours (``d_H <= d_th``) whose loops
   close a consistent cycle through odometry (``consistent``), and opposed when they are
   neighbours whose loops cannot both hold;
2. the linked components are the *groups*: a true revisit is one long group, since its loops
   chain along the whole stretch driven twice, while a shifted copy only lasts as long as the
   appearance that misleads;
3. groups are taken by decreasing weight (their number of hypotheses), each kept unless it
   opposes a group already kept.

Without a cycle test (no relative poses or no odometry) nothing is opposed and every hypothesis
is kept.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from loopgraph.frontend.evidence.neighbours import hypothesis_distances

__all__ = ["consistency_edges", "select_groups", "selected_groups"]


def consistency_edges(
    pairs: np.ndarray, d_th: float, consistent: Callable[[int, np.ndarray], np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Neighbouring hypotheses that agree and that oppose each other.

    Parameters
    ----------
    pairs : ndarray, shape (K, 2), int
        ``(query, match)`` frames of the hypotheses.
    d_th : float
        Neighbour distance ``d_H`` [frames] (``neighbours.hypothesis_distances``).
    consistent : callable
        ``consistent(k, near)`` -> bool (len(near),), as ``ds_filter.cycle_agreement`` returns.

    Returns
    -------
    agree, oppose : ndarray, shape (E, 2) and (F, 2), int
        Index pairs ``(k, j)``, ``k < j``, into ``pairs``.
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    verdicts: dict[tuple[int, int], bool] = {}
    for k in range(len(pairs)):
        d = hypothesis_distances(pairs, k)
        near = np.flatnonzero(d <= d_th)
        near = near[near != k]
        if near.size == 0:
            continue
        for j, ok in zip(near, np.asarray(consistent(k, near), dtype=bool), strict=True):
            # the cycle seen from either end: its gaps differ slightly, both must hold
            key = (min(k, int(j)), max(k, int(j)))
            verdicts[key] = verdicts.get(key, True) and bool(ok)
    agree = [key for key, ok in verdicts.items() if ok]
    oppose = [key for key, ok in verdicts.items() if not ok]
    as_array = lambda edges: np.array(sorted(edges), dtype=np.int64).reshape(-1, 2)  # noqa: E731
    return as_array(agree), as_array(oppose)


def select_groups(count: int, agree: np.ndarray, oppose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Keep the larger of every two opposed groups, greedily from the largest group down.

    Parameters
    ----------
    count : int
        Number of hypotheses K.
    agree, oppose : ndarray, shape (E, 2) and (F, 2), int
        From ``consistency_edges``.

    Returns
    -------
    kept : ndarray, shape (K,), bool
    group_size : ndarray, shape (K,), int
        Size of each hypothesis's group.
    """
    agree = np.asarray(agree, dtype=np.int64).reshape(-1, 2)
    oppose = np.asarray(oppose, dtype=np.int64).reshape(-1, 2)
    graph = coo_matrix((np.ones(len(agree)), (agree[:, 0], agree[:, 1])), shape=(count, count))
    n_groups, label = connected_components(graph, directed=False)
    size = np.bincount(label, minlength=n_groups)
    rivals: dict[int, set[int]] = {}
    for a, b in label[oppose]:
        if a != b:
            rivals.setdefault(int(a), set()).add(int(b))
            rivals.setdefault(int(b), set()).add(int(a))
    kept_groups: set[int] = set()
    # largest first; among equals the group of the earliest hypothesis (labels follow input order)
    for g in np.argsort(-size, kind="stable"):
        if not rivals.get(int(g), set()) & kept_groups:
            kept_groups.add(int(g))
    kept = np.array([int(g) in kept_groups for g in label], dtype=bool)
    return kept, size[label]


def selected_groups(
    pairs: np.ndarray, d_th: float, consistent: Callable[[int, np.ndarray], np.ndarray] | None
) -> tuple[np.ndarray, np.ndarray]:
    """``select_groups`` over ``consistency_edges``; all kept (each its own group) without a test."""
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    if consistent is None or len(pairs) == 0:
        return np.ones(len(pairs), dtype=bool), np.ones(len(pairs), dtype=np.int64)
    agree, oppose = consistency_edges(pairs, d_th, consistent)
    return select_groups(len(pairs), agree, oppose)
