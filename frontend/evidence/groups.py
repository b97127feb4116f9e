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

**Offset consensus** (``offset_deviations``; not in the paper either). The cycle test compares a
hypothesis with each neighbour under a drift allowance that grows with the path between them, so
a near miss (a loop claiming "same place" for frames 1.6-2.4 m apart, inside a true revisit)
passes it against neighbours a few metres along. But a group stands for one revisit, and all its
loops should agree on one offset between the two passes: ``O_j = P_m_j T_j P_q_j^-1`` maps the
second pass's odometry frame into the first's. Applied at a member's query frame, the group
neighbours' offsets predict where that query lies in the first pass; their component-wise median
is the group's consensus, robust to the member itself and to a few others being wrong, and the
member's own loop ``P_m T`` puts it somewhere: the distance between the two is the member's
deviation. Only group neighbours inside eq. 5's ``d_th`` vote, so the drift between voter and
member is that of a few metres driven, not of the whole revisit.

**Joining a kept group** (``joined_groups``; not in the paper either). Eq. 5 weighs a neighbour
by its frame distance, so a loop at either end of a revisit, or where the revisit is short, has
neighbours on one side only and collects less support than one in the middle, although every
neighbour agrees with it. The paper leaves such a hypothesis out as undecided. Once the groups
are decided, a hypothesis that missed the threshold but agrees (the cycle test, from both ends)
with kept neighbours of one group and opposes none of the kept hypotheses is the same revisit
continued: it joins that group, and the offset consensus then judges it like every member.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from loopgraph.frontend.evidence.neighbours import hypothesis_distances

__all__ = [
    "consistency_edges",
    "group_labels",
    "joined_groups",
    "offset_deviations",
    "select_groups",
    "selected_groups",
]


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


def group_labels(count: int, agree: np.ndarray) -> np.ndarray:
    """Group of each of ``count`` hypotheses: the connected components of ``agree`` (E, 2), shape (K,)."""
    agree = np.asarray(agree, dtype=np.int64).reshape(-1, 2)
    graph = coo_matrix((np.ones(len(agree)), (agree[:, 0], agree[:, 1])), shape=(count, count))
    return connected_components(graph, directed=False)[1]


def offset_deviations(
    pairs: np.ndarray, relative: np.ndarray, poses: np.ndarray, label: np.ndarray, d_th: float
) -> np.ndarray:
    """Distance of each loop from its group's consensus offset between the two passes, shape (K,) [m].

    Parameters
    ----------
    pairs : ndarray, shape (K, 2), int
        ``(query, match)`` frames.
    relative : ndarray, shape (K, 3, 3)
        Each loop's ``T_match_query``.
    poses : ndarray, shape (N, 3, 3)
        Odometry poses ``T_odom_body`` per frame.
    label : ndarray, shape (K,), int
        Group of each loop (``group_labels``).
    d_th : float
        Only group members within this ``d_H`` [frames] vote.

    Returns
    -------
    ndarray, shape (K,)
        ``|P_m T - median_j(P_m_j T_j P_q_j^-1 P_q)|`` over the voting members ``j``; NaN for a
        loop without one.
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    relative = np.asarray(relative, dtype=np.float64).reshape(-1, 3, 3)
    label = np.asarray(label)
    offsets = poses[pairs[:, 1]] @ relative @ np.linalg.inv(poses[pairs[:, 0]])
    claimed = (poses[pairs[:, 1]] @ relative)[:, :2, 2]
    out = np.full(len(pairs), np.nan)
    for k in range(len(pairs)):
        voters = np.flatnonzero((label == label[k]) & (hypothesis_distances(pairs, k) <= d_th))
        voters = voters[voters != k]
        if voters.size:
            predicted = (offsets[voters] @ poses[pairs[k, 0]])[:, :2, 2]
            out[k] = float(np.linalg.norm(claimed[k] - np.median(predicted, axis=0)))
    return out


def joined_groups(
    kept: np.ndarray, candidates: np.ndarray, agree: np.ndarray, oppose: np.ndarray, label: np.ndarray
) -> np.ndarray:
    """The kept group each candidate joins, or -1: it agrees with kept members of one group only
    and opposes no kept hypothesis.

    Parameters
    ----------
    kept, candidates : ndarray, shape (K,), bool
        Hypotheses kept by group selection, and those that may join (not kept).
    agree, oppose : ndarray, shape (E, 2) and (F, 2), int
        ``consistency_edges`` over all K hypotheses.
    label : ndarray, shape (K,), int
        Group of each kept hypothesis (ignored elsewhere).

    Returns
    -------
    ndarray, shape (K,), int
        The group joined; -1 for every hypothesis that joins none (kept ones included).
    """
    kept, candidates = np.asarray(kept, dtype=bool), np.asarray(candidates, dtype=bool) & ~np.asarray(kept)
    friends: dict[int, set[int]] = {}
    for a, b in np.asarray(agree, dtype=np.int64).reshape(-1, 2):
        for c, k in ((a, b), (b, a)):
            if candidates[c] and kept[k]:
                friends.setdefault(int(c), set()).add(int(label[k]))
    opposed = {int(c) for a, b in np.asarray(oppose, dtype=np.int64).reshape(-1, 2)
               for c, k in ((a, b), (b, a)) if candidates[c] and kept[k]}  # fmt: skip
    out = np.full(len(kept), -1, dtype=np.int64)
    for c, groups in friends.items():
        if len(groups) == 1 and c not in opposed:
            out[c] = groups.pop()
    return out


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
    oppose = np.asarray(oppose, dtype=np.int64).reshape(-1, 2)
    label = group_labels(count, agree)
    size = np.bincount(label)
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
