"""Evidence a loop hypothesis gets from its neighbours along the exploration path (seed 000, eqs. 5-7).

A hypothesis ``a`` says frames (or place prototypes) ``query_a`` and ``match_a`` show one place.
Another hypothesis ``b`` nearby on the path, both of its ends close to ``a``'s, is evidence for
``a``: the further away, the less it says. Its distance is ``d_H``, the sum of the two prototype
distances in exploration frames, and eq. 5 turns that into the weight ``xi`` in [0, 1] (the
paper's "ignorance function"; the mass left on ``Theta`` is ``1 - xi``). Each neighbour's masses
are then eq. 7 with its own similarity ``s_b``, and they are combined with ``a``'s initial masses
(its own similarity, ``initial_ignorance`` on ``Theta``).

Pure functions over arrays of frame indices and similarities; no images.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from loopgraph.frontend.evidence.dempster_shafer import (
    H,
    MassFunction,
    binary_mass,
    combine_dempster,
    combine_yager,
    support,
)

__all__ = ["RULES", "Evidence", "neighbour_weight", "hypothesis_distances", "collect_evidence"]

RULES = {"dempster": combine_dempster, "yager": combine_yager}


def neighbour_weight(d_h: np.ndarray | float, d_th: float) -> np.ndarray:
    """Eq. 5: ``xi = 1 - sin(d_H pi / (2 d_th))`` for ``d_H <= d_th``, else 0.

    Parameters
    ----------
    d_h : float or ndarray
        Hypothesis distances [exploration frames], >= 0.
    d_th : float
        Distance threshold [frames], > 0.

    Returns
    -------
    ndarray, same shape as ``d_h``, in [0, 1]
    """
    if not d_th > 0:
        raise ValueError(f"d_th must be > 0, got {d_th}")
    d = np.asarray(d_h, dtype=np.float64)
    return np.where(d <= d_th, 1.0 - np.sin(np.minimum(d, d_th) * np.pi / (2.0 * d_th)), 0.0)


def hypothesis_distances(pairs: np.ndarray, k: int) -> np.ndarray:
    """``d_H`` from hypothesis ``k`` to every hypothesis, shape (K,) [frames].

    The sum of the distances between corresponding ends, ``|q_a - q_b| + |m_a - m_b|``, taking
    the better of the two ways to pair the ends (a revisit driven backwards pairs them crosswise
    in time, but the first end of each stays its earlier frame, so the direct pairing is almost
    always the smaller).

    Parameters
    ----------
    pairs : ndarray, shape (K, 2), int
        ``(query, match)`` frame (or prototype) indices of every hypothesis.
    """
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    q, m = pairs[k]
    direct = np.abs(pairs[:, 0] - q) + np.abs(pairs[:, 1] - m)
    crossed = np.abs(pairs[:, 0] - m) + np.abs(pairs[:, 1] - q)
    return np.minimum(direct, crossed)


@dataclass(frozen=True)
class Evidence:
    """One hypothesis before and after evidence collection.

    Attributes
    ----------
    before, after : MassFunction
        Its initial masses and the combination with every neighbour's (over ``{H, notH}``).
    support, plausibility : float
        ``Spt(H)`` and ``Pls(H)`` of ``after`` (eq. 3).
    neighbours : int
        How many hypotheses gave evidence (``0 < d_H <= d_th``, or a shared pair).
    conflict : float
        Largest conflict ``K`` met while combining (1 would be total).
    """

    before: MassFunction
    after: MassFunction
    support: float
    plausibility: float
    neighbours: int
    conflict: float


def collect_evidence(
    pairs: np.ndarray,
    similarities: np.ndarray,
    initial_ignorance: float = 0.25,
    d_th: float = 10.0,
    rule: str = "dempster",
    sources: tuple[np.ndarray, np.ndarray] | None = None,
    independent: list[MassFunction] | None = None,
    independent_rule: str = "yager",
    consistent: Callable[[int, np.ndarray], np.ndarray] | None = None,
) -> list[Evidence]:
    """Eqs. 5-7 for every hypothesis: own masses, then each neighbour's, combined by ``rule``.

    Parameters
    ----------
    pairs : ndarray, shape (K, 2), int
        ``(query, match)`` of the hypotheses to decide [frames or prototype frame indices].
    similarities : ndarray, shape (K,), in [0, 1]
        Their visual similarity ``s_V`` (eq. 6), the initial belief in ``H``.
    initial_ignorance : float in [0, 1]
        Mass on ``Theta`` of a hypothesis's own masses (paper: 0.25).
    d_th : float
        Eq. 5's threshold [frames].
    rule : {"dempster", "yager"}
    sources : (pairs (S, 2), similarities (S,)), optional
        The hypotheses that give evidence; default the hypotheses themselves. A source with the
        same pair as the hypothesis is the hypothesis itself and is skipped.
    independent : list of MassFunction, optional
        One more source per hypothesis (e.g. ``frontend.evidence.odometry``), combined last.
    independent_rule : {"yager", "dempster"}
        Rule for that source. Yager's by default: a source of another kind that contradicts the
        images should leave doubt (ignorance), not be normalised away by agreeing neighbours.
    consistent : callable, optional
        ``consistent(k, near)`` -> bool array (len(near),): whether hypothesis ``k`` and each
        source in ``near`` can both hold (e.g. ``frontend.evidence.odometry.cycle_gaps`` under a
        tolerance; not in the paper). An inconsistent neighbour's eq. 7 masses are swapped: its
        belief goes to ``notH``, since the two cannot both be true. Default: all consistent.

    Returns
    -------
    list of Evidence, one per hypothesis, in input order
    """
    if independent is not None and len(independent) != len(pairs):
        raise ValueError(f"independent needs one mass function per hypothesis ({len(pairs)})")
    if rule not in RULES or independent_rule not in RULES:
        raise ValueError(f"unknown combination rule {rule!r}; use one of {', '.join(RULES)}")
    if not 0.0 <= initial_ignorance <= 1.0:
        raise ValueError(f"initial_ignorance must be in [0, 1], got {initial_ignorance}")
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    sims = np.clip(np.asarray(similarities, dtype=np.float64), 0.0, 1.0)
    if sims.shape != (len(pairs),):
        raise ValueError(f"similarities must be ({len(pairs)},), got {sims.shape}")
    src_pairs, src_sims = (pairs, sims) if sources is None else sources
    src_pairs = np.asarray(src_pairs, dtype=np.int64).reshape(-1, 2)
    src_sims = np.clip(np.asarray(src_sims, dtype=np.float64), 0.0, 1.0)
    combine = RULES[rule]
    out = []
    for k in range(len(pairs)):
        before = binary_mass(float(sims[k]), 1.0 - initial_ignorance)
        both = np.vstack([pairs[k : k + 1], src_pairs])
        d = hypothesis_distances(both, 0)[1:]
        same = (src_pairs[:, 0] == pairs[k, 0]) & (src_pairs[:, 1] == pairs[k, 1])
        near = np.flatnonzero((d <= d_th) & ~same)
        weights = neighbour_weight(d[near], d_th)
        agrees = np.ones(len(near), dtype=bool) if consistent is None else consistent(k, near)
        after, worst, used = before, 0.0, 0
        for j, xi, ok in zip(near, weights, agrees, strict=True):
            if xi <= 0.0:
                continue
            belief = float(src_sims[j]) if ok else 1.0 - float(src_sims[j])
            after, k_conflict = combine(after, binary_mass(belief, float(xi)))
            worst, used = max(worst, k_conflict), used + 1
        if independent is not None:
            after, k_conflict = RULES[independent_rule](after, independent[k])
            worst = max(worst, k_conflict)
        out.append(Evidence(before, after, support(after, {H}), 1.0 - support(after, {"notH"}), used, worst))
    return out
