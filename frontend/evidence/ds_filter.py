"""The Dempster-Shafer filter stage between any loop-closure method and the back end (seed 000, eqs. 5-7).

Each hypothesis becomes a mass function over ``{H, notH}``: its belief (the method's score,
optionally rescaled above ``score_floor``) on ``H``, the rest on ``notH``, and ``ignorance`` on
``Theta`` (eq. 7 with ``xi = 1 - ignorance``). Every other hypothesis within ``d_th`` along the
trajectory adds eq. 7's masses weighted by eq. 5 (``frontend.evidence.neighbours``). Only the
hypotheses whose support ``Spt(H)`` reaches ``threshold`` continue, with that support as their
score (the loop's prior belief in the back end) and their masses before and after in
``evidence``. An isolated hypothesis keeps its own masses, so its support is at most
``1 - ignorance``: with ``threshold`` above that, only hypotheses confirmed by neighbours pass,
as in the paper (isolated ones cannot be decided and are left out).

Given the run's odometry, a second source (not in the paper, ``frontend.evidence.odometry``)
puts mass on ``notH`` when the two frames are further apart than the odometry's drift allows;
it is combined last by Yager's rule, so that a contradiction leaves doubt instead of being
normalised away by agreeing neighbours. When the hypotheses carry relative poses, odometry also
decides which neighbours agree (not in the paper): a neighbour whose loop cannot hold together
with the hypothesis's (``frontend.evidence.odometry.cycle_gaps`` above ``cycle_tolerance`` plus
the drift allowance) is evidence against it, not for it. Last, of two groups of passed
hypotheses that cannot both hold, only the larger is kept, and a member further than
``offset_tolerance`` from its group's consensus offset between the two passes is dropped
(``frontend.evidence.groups``; neither in the paper). With ``join_groups`` (off by default) a
hypothesis that missed the threshold may join a kept group it agrees with before that last test.

Deviations from the paper (seed 000) beyond those: the paper's belief is the prototypes' visual
similarity (eq. 6); here it is the method's score, or with ``belief`` an entry of the
hypothesis's evidence, for methods whose score is not a belief in the loop (``laser-bayes``:
the ICP inlier fraction instead of its node posterior). The paper decides once, on all
hypotheses, and has no evidence against a hypothesis other than a neighbour's low similarity
("only positive evidence can be collected"); the cycle test, group selection and the offset
consensus are evidence against from geometry, which the paper's images cannot give.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from loopgraph.frontend.evidence.dempster_shafer import NOT_H, H
from loopgraph.frontend.evidence.groups import (
    consistency_edges,
    group_labels,
    joined_groups,
    offset_deviations,
    select_groups,
)
from loopgraph.frontend.evidence.neighbours import RULES, Evidence, collect_evidence
from loopgraph.frontend.evidence.odometry import cycle_gaps, heading_gaps, odometry_mass, path_lengths
from loopgraph.frontend.types import LoopHypothesis

__all__ = [
    "DsFilterConfig",
    "DsFilterResult",
    "BELIEF_KEY",
    "MASS_KEYS",
    "belief_values",
    "beliefs",
    "consistent_subset",
    "cycle_agreement",
    "ds_filter",
    "mass_columns",
    "odometry_evidence",
]

MASS_KEYS = (
    "ds_before_h", "ds_before_not_h", "ds_before_theta",
    "ds_after_h", "ds_after_not_h", "ds_after_theta", "ds_support", "ds_plausibility",
)  # fmt: skip


@dataclass(frozen=True)
class DsFilterConfig:
    """Parameters of the Dempster-Shafer filter.

    Attributes
    ----------
    ignorance : float in [0, 1]
        Initial ignorance of every hypothesis, ``m(Theta)`` of its own masses (paper: 0.25). One
        value per run, i.e. per method: a method whose scores say less deserves more.
    d_th : float
        Eq. 5's distance threshold [frames]: neighbours with ``d_H`` beyond it give no evidence.
        20 (the sum of both ends' offsets, so about 10 frames either way along a revisit): on
        ``fs``'s default synthetic run 10 kept 145 of 168 correct hypotheses, 20 kept 162.
    threshold : float in [0, 1]
        Keep a hypothesis when its support after evidence is at least this.
    rule : {"dempster", "yager"}
        Combination rule; Yager's moves conflict to ignorance instead of renormalising.
    odometry_drift : float
        Odometry error allowed per metre driven [m/m] (``frontend.evidence.odometry``); 0 turns
        both odometry sources off.
    odometry_min_sigma : float
        Smallest allowance of the odometry source [m].
    heading_drift : float
        Heading error allowed per metre driven [rad/m] when the hypotheses carry relative poses
        (``frontend.evidence.odometry``, not in the paper); 0 compares positions only. 0.012
        removed the 90 deg junction matches of ``laser-bayes`` with its wider gate (12-13 wrong
        poses per seed, none left) but costs ``fs`` (coarse Fourier-phase headings) up to 11 % of
        its correct loops. 0.05 (the default) is the smallest of 0.03-0.06 that costs ``fs`` none
        of its correct loops on synthetic seeds 0 and 3-5; it catches gross errors only: on seeds
        1, 2 and 6 it removed the 3, 6 and 2 ``fs`` loops whose heading was off by pi (a reversed
        revisit matched the same way round), with them seed 2's one wrong loop, and changed no
        ``laser-bayes`` result (seeds 0-2).
    heading_min_sigma : float
        Smallest heading allowance [rad].
    cycle_tolerance : float or None
        Largest cycle error [m] (plus ``odometry_drift`` times the path driven along both ends)
        at which a neighbour still agrees with a hypothesis; None: every neighbour agrees, as in
        the paper. 0.75 m: on ``fs``'s default synthetic run (seed 0) 0.5 m kept 158 of 168
        correct hypotheses, 0.75 m 162 with no wrong one, 1.0 m let one near miss through.
    score_floor : float in [0, 1)
        The belief of a hypothesis is ``(score - score_floor) / (1 - score_floor)``, clipped to
        [0, 1] (not in the paper). 0 uses the score as it is; a method whose scores crowd just
        below 1 (``fs``'s cosine similarity: different places score 0.95-0.99) needs a floor so
        that its belief spans [0, 1].
    belief : str
        What the belief in ``H`` is read from: ``"auto"`` (the default: the hypothesis's
        ``evidence["belief"]`` when its method states one, else its score), ``"score"`` (the
        score, as the paper's eq. 6 similarity) or the name of an entry of its ``evidence`` in
        [0, 1] (not in the paper), in every case rescaled by ``score_floor``. For a method whose score is not
        a belief in the loop: ``laser-bayes``'s score is its node posterior, below 0.01 for 208
        of the 232 ICP-verified loops of its default synthetic run (seed 0), so eq. 7 turned
        almost every neighbour into evidence against and the filter kept 10 of 192 correct
        loops; ``"icp_inlier_fraction"`` (the share of the query scan the alignment explains:
        1st percentile 0.86 and median 0.98 over correct poses, 0.60-0.90 over wrong ones, seeds
        0-2) kept 191 with no wrong pose.
    group_selection : bool
        After the threshold, keep only the larger of two mutually inconsistent groups of passed
        hypotheses (``frontend.evidence.groups``; needs the cycle test). On ``fs``'s default
        synthetic hypotheses it removed 12 of the 14 (seed 1) and 5 of the 10 (seed 2) wrong
        ones that passed, and no correct one.
    offset_tolerance : float or None
        With group selection: drop a kept hypothesis further than this [m] from its group's
        consensus offset between the two passes (``frontend.evidence.groups.offset_deviations``;
        not in the paper). None: no such test. 1.0 m, chosen on ``fs``'s synthetic seeds 0 and
        3-5 (0 wrong left, at most one correct loop lost per seed); on seeds 1 and 2, held out,
        wrong loops reaching the back end fell from 1 and 5 to 0 and 1, correct kept 92 %.
    join_groups : bool
        With group selection: a hypothesis that missed ``threshold`` joins a kept group when it
        agrees (cycle test, both ends) with kept members of that group only and opposes no kept
        hypothesis, and then faces the offset consensus like every member
        (``frontend.evidence.groups.joined_groups``; not in the paper, which leaves a
        hypothesis with too little neighbour evidence undecided). Eq. 5 weighs neighbours by
        frame distance, so a loop at the end of a revisit, with neighbours on one side only,
        collects less support than one in the middle although all of them agree. Off: on
        ``fs``'s synthetic tuning seeds 0 and 3-5 it kept 2-3 more correct loops per seed and no
        wrong one, but moved the ATE by -1.5 to +3.6 mm (``docs/benchmarks/ds.md``, last section).
    """

    ignorance: float = 0.25
    d_th: float = 20.0
    threshold: float = 0.9
    rule: str = "dempster"
    score_floor: float = 0.0
    odometry_drift: float = 0.15
    odometry_min_sigma: float = 1.0
    cycle_tolerance: float | None = 0.75
    belief: str = "auto"
    heading_drift: float = 0.05
    heading_min_sigma: float = 0.2
    group_selection: bool = True
    offset_tolerance: float | None = 1.0
    join_groups: bool = False

    def __post_init__(self) -> None:
        if not 0.0 <= self.ignorance <= 1.0:
            raise ValueError(f"ignorance must be in [0, 1], got {self.ignorance}")
        if not self.d_th > 0:
            raise ValueError(f"d_th must be > 0 [frames], got {self.d_th}")
        if not 0.0 <= self.threshold <= 1.0:
            raise ValueError(f"threshold must be in [0, 1], got {self.threshold}")
        if self.rule not in RULES:
            raise ValueError(f"rule must be one of {', '.join(RULES)}, got {self.rule!r}")
        if self.heading_drift < 0 or not self.heading_min_sigma > 0:
            raise ValueError("heading_drift must be >= 0 and heading_min_sigma > 0")
        if self.odometry_drift < 0 or not self.odometry_min_sigma > 0:
            raise ValueError("odometry_drift must be >= 0 and odometry_min_sigma > 0")
        if self.cycle_tolerance is not None and not self.cycle_tolerance >= 0:
            raise ValueError(f"cycle_tolerance must be >= 0 [m] or None, got {self.cycle_tolerance}")
        if not 0.0 <= self.score_floor < 1.0:
            raise ValueError(f"score_floor must be in [0, 1), got {self.score_floor}")
        if self.offset_tolerance is not None and not self.offset_tolerance > 0:
            raise ValueError(f"offset_tolerance must be > 0 [m] or None, got {self.offset_tolerance}")
        if not isinstance(self.belief, str) or not self.belief:
            raise ValueError(f'belief must be "auto", "score" or an evidence name, got {self.belief!r}')


@dataclass(frozen=True)
class DsFilterResult:
    """What the filter made of a method's hypotheses.

    Attributes
    ----------
    kept : tuple of LoopHypothesis
        The hypotheses that passed, score = support, ``MASS_KEYS`` added to their evidence.
    evidence : tuple of Evidence
        Masses before and after, support and plausibility of *every* input hypothesis, in order.
    passed : ndarray, shape (K,), bool
        Which input hypotheses were kept.
    """

    kept: tuple[LoopHypothesis, ...]
    evidence: tuple[Evidence, ...]
    passed: np.ndarray


def mass_columns(evidence: Evidence) -> dict[str, float]:
    """The ``MASS_KEYS`` numbers of one hypothesis's evidence."""
    b, a = evidence.before, evidence.after
    return {
        "ds_before_h": b[{H}], "ds_before_not_h": b[{NOT_H}], "ds_before_theta": b.ignorance,
        "ds_after_h": a[{H}], "ds_after_not_h": a[{NOT_H}], "ds_after_theta": a.ignorance,
        "ds_support": evidence.support, "ds_plausibility": evidence.plausibility,
    }  # fmt: skip


def beliefs(scores: np.ndarray, floor: float) -> np.ndarray:
    """Scores rescaled to beliefs, ``clip((score - floor) / (1 - floor), 0, 1)``, shape of ``scores``."""
    return np.clip((np.asarray(scores, dtype=np.float64) - floor) / (1.0 - floor), 0.0, 1.0)


BELIEF_KEY = "belief"
"""The evidence entry in which a method states its own belief in a loop, in [0, 1], when its score
is not one (``laser-bayes``: the ICP inlier fraction; its score is a node posterior)."""


def belief_values(hypotheses: list[LoopHypothesis], source: str = "auto") -> np.ndarray:
    """Each hypothesis's score, or its evidence entry ``source``, shape (K,).

    ``"auto"``: the entry ``BELIEF_KEY`` where a hypothesis has it, else its score.

    Raises
    ------
    ValueError
        A hypothesis has no such evidence entry.
    """
    if source == "score":
        return np.array([h.score for h in hypotheses], dtype=np.float64)
    if source == "auto":
        return np.array([h.evidence.get(BELIEF_KEY, h.score) for h in hypotheses], dtype=np.float64)
    missing = [h for h in hypotheses if source not in h.evidence]
    if missing:
        h = missing[0]
        raise ValueError(
            f"DS filter belief {source!r}: hypothesis ({h.query}, {h.match}) of method {h.method} has "
            f"no such evidence (it has: {', '.join(sorted(h.evidence)) or 'none'})"
        )
    return np.array([h.evidence[source] for h in hypotheses], dtype=np.float64)


def _unit(value: float) -> float:
    """``value`` clipped to [0, 1] (a support may exceed 1 by a rounding error)."""
    return float(min(max(value, 0.0), 1.0))


def odometry_evidence(
    pairs: np.ndarray, positions: np.ndarray, config: DsFilterConfig, headings: np.ndarray | None = None
) -> list:
    """Odometry masses of each ``(query, match)`` pair from the run's positions, shape (N, 2) [m], and
    with ``headings`` (K,) [rad] (``odometry.heading_gaps``) from the headings too."""
    driven = path_lengths(positions)
    gaps = np.linalg.norm(positions[pairs[:, 0]] - positions[pairs[:, 1]], axis=1)
    lengths = driven[pairs[:, 0]] - driven[pairs[:, 1]]
    rate = config.heading_drift if headings is not None else 0.0
    headings = np.zeros(len(pairs)) if headings is None else np.asarray(headings, dtype=np.float64)
    return [
        odometry_mass(float(g), float(L), config.odometry_drift, config.odometry_min_sigma,
                      heading_gap=float(t), heading_rate=rate, min_heading_sigma=config.heading_min_sigma)
        for g, L, t in zip(gaps, lengths, headings, strict=True)
    ]  # fmt: skip


def cycle_agreement(
    hypotheses: list[LoopHypothesis], poses: np.ndarray, config: DsFilterConfig
) -> Callable[[int, np.ndarray], np.ndarray] | None:
    """``collect_evidence``'s ``consistent`` test from odometry poses (N, 3, 3), or None when a
    hypothesis has no 2-D relative pose (or the config turns the test off)."""
    if (
        config.cycle_tolerance is None
        or config.odometry_drift <= 0
        or poses.ndim != 3
        or poses.shape[1:] != (3, 3)
    ):
        return None
    if any(h.T_match_query is None or np.shape(h.T_match_query) != (3, 3) for h in hypotheses):
        return None
    pairs = np.array([(h.query, h.match) for h in hypotheses], dtype=np.int64)
    relative = np.stack([np.asarray(h.T_match_query, dtype=np.float64) for h in hypotheses])
    driven = path_lengths(poses[:, :2, -1])

    def consistent(k: int, near: np.ndarray) -> np.ndarray:
        q, m = pairs[k]
        along = np.abs(driven[q] - driven[pairs[near, 0]]) + np.abs(driven[m] - driven[pairs[near, 1]])
        allowed = config.cycle_tolerance + config.odometry_drift * along
        return cycle_gaps(poses, pairs, relative, k, near) <= allowed

    return consistent


def ds_filter(
    hypotheses: list[LoopHypothesis], config: DsFilterConfig | None = None, odometry: np.ndarray | None = None
) -> DsFilterResult:
    """Collect neighbour evidence for every hypothesis and keep those with enough support.

    Parameters
    ----------
    hypotheses : list of LoopHypothesis
        A method's final hypotheses (any method; only query, match and score are read).
    config : DsFilterConfig, optional
    odometry : ndarray, shape (N, 3, 3) or (N, 2), optional
        The run's odometry poses (or positions) [m], indexed by frame; enables the odometry source.

    Returns
    -------
    DsFilterResult
    """
    config = config or DsFilterConfig()
    if not hypotheses:
        return DsFilterResult((), (), np.zeros(0, dtype=bool))
    pairs = np.array([(h.query, h.match) for h in hypotheses], dtype=np.int64)
    belief = beliefs(belief_values(hypotheses, config.belief), config.score_floor)
    independent, consistent = None, None
    if odometry is not None and config.odometry_drift > 0:
        odometry = np.asarray(odometry, dtype=np.float64)
        positions = odometry[:, :2, -1] if odometry.ndim == 3 else odometry.reshape(-1, 2)
        consistent = cycle_agreement(hypotheses, odometry, config)
        headings = None
        if consistent is not None and config.heading_drift > 0:  # 2-D relative poses and odometry poses
            relative = np.stack([np.asarray(h.T_match_query, dtype=np.float64) for h in hypotheses])
            headings = heading_gaps(odometry, pairs, relative)
        independent = odometry_evidence(pairs, positions, config, headings)
    evidence = collect_evidence(
        pairs,
        belief,
        config.ignorance,
        config.d_th,
        config.rule,
        independent=independent,
        consistent=consistent,
    )
    passed = np.array([e.support >= config.threshold for e in evidence], dtype=bool)
    if config.group_selection and consistent is not None:
        passed = consistent_subset(hypotheses, odometry, config, undecided=~passed)
    kept = tuple(
        dataclasses.replace(h, score=_unit(e.support), evidence={**h.evidence, **mass_columns(e)})
        for h, e, ok in zip(hypotheses, evidence, passed, strict=True)
        if ok
    )
    return DsFilterResult(kept, tuple(evidence), passed)


def consistent_subset(
    hypotheses: list[LoopHypothesis],
    odometry: np.ndarray | None,
    config: DsFilterConfig,
    undecided: np.ndarray | None = None,
) -> np.ndarray:
    """Which hypotheses survive group selection (``frontend.evidence.groups``), shape (K,).

    Of two opposed groups of decided hypotheses the larger is kept; with ``config.join_groups``
    an ``undecided`` one (it missed the threshold) joins a kept group it agrees with and
    opposes no kept hypothesis (``groups.joined_groups``); then, with
    ``config.offset_tolerance``, a member further than that from its group's consensus offset
    (``groups.offset_deviations``) is dropped. Without ``undecided`` every hypothesis is decided;
    an undecided one that joins no group is not kept. All decided ones are kept when
    ``config.group_selection`` is off or the cycle test cannot run (no odometry poses (N, 3, 3),
    or a hypothesis without a 2-D relative pose).
    """
    undecided = np.zeros(len(hypotheses), dtype=bool) if undecided is None else np.asarray(undecided, bool)
    if not config.group_selection or odometry is None or not hypotheses:
        return ~undecided
    poses = np.asarray(odometry, dtype=np.float64)
    consistent = cycle_agreement(hypotheses, poses, config)
    if consistent is None:
        return ~undecided
    if undecided.any() and not config.join_groups:  # they neither vote nor join: leave them out
        decided = np.flatnonzero(~undecided)
        out = np.zeros(len(hypotheses), dtype=bool)
        if decided.size:
            out[decided] = consistent_subset([hypotheses[k] for k in decided], poses, config)
        return out
    pairs = np.array([(h.query, h.match) for h in hypotheses], dtype=np.int64)
    agree, oppose = consistency_edges(pairs, config.d_th, consistent)
    decided = np.flatnonzero(~undecided)
    position = np.full(len(pairs), -1)
    position[decided] = np.arange(len(decided))

    def among_decided(edges: np.ndarray) -> np.ndarray:
        both = (position[edges[:, 0]] >= 0) & (position[edges[:, 1]] >= 0)
        return position[edges[both]].reshape(-1, 2)

    label = np.full(len(pairs), -1)
    kept = np.zeros(len(pairs), dtype=bool)
    kept[decided] = select_groups(len(decided), among_decided(agree), among_decided(oppose))[0]
    label[decided] = group_labels(len(decided), among_decided(agree))
    joined = joined_groups(kept, undecided, agree, oppose, label)
    kept |= joined >= 0
    label = np.where(joined >= 0, joined, label)
    return _offset_consensus(kept, pairs, hypotheses, poses, label, config)


def _offset_consensus(kept, pairs, hypotheses, poses, label, config: DsFilterConfig) -> np.ndarray:
    """``kept`` (K,) less the members further than ``config.offset_tolerance`` from their group's
    consensus offset (``groups.offset_deviations``; only kept hypotheses vote)."""
    if config.offset_tolerance is None:
        return kept
    members = np.flatnonzero(kept)
    relative = np.stack([np.asarray(hypotheses[k].T_match_query, dtype=np.float64) for k in members])
    deviation = offset_deviations(pairs[members], relative, poses, label[members], config.d_th)
    out = kept.copy()
    # NaN (no voter: a group of one) compares False, so such a loop stays
    out[members] = ~(deviation > config.offset_tolerance)
    return out
