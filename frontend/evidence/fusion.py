"""Fusion of several loop-closure methods' hypotheses by Dempster's rule, as pure functions.

Each *source* (a method run on the same frames) hands its best candidate of every query frame.
Per source (``source_evidence``):

1. its score becomes a belief through the source's calibration (``frontend.evidence.calibration``),
   and its own masses over ``{H, notH}`` are eq. 7 of seed 000 with that belief and the source's
   *measured* ignorance on ``Theta``;
2. the source's other hypotheses within ``d_th`` along the path *that it accepted* add their
   eq. 5-7 evidence (``frontend.evidence.neighbours``), a neighbour whose loop cannot close a
   consistent cycle with this one through odometry counting against it
   (``ds_filter.cycle_agreement``). A candidate the source did not accept gets this evidence but
   gives none: in the paper a hypothesis exists only for two places the images already put in one
   cluster, so no neighbour is a pair the images reject; as the DS filter stage, which sees a
   method's accepted hypotheses only. Counted as neighbours too, the candidates at the ends of a
   revisit (low beliefs, a dozen within ``d_th``) compound their ``notH`` by Dempster's rule onto
   the correct ones there (Lip6 Outdoor, ``appearance``: R@100P 96.35 % with them, 98.18 %
   without; ``docs/benchmarks/fusion.md``).

Across sources (``group_hypotheses``, ``fuse_groups``): hypotheses of different sources for the
same or neighbouring frame pairs, ``d_H = |q - q'| + |m - m'| <= tolerance`` frames, form one
group (at most one hypothesis per source, greedily from the highest support down); a group's
masses are the Dempster combination of its members' (a source with no hypothesis there adds
nothing: the vacuous mass), and the conflict ``K`` of that combination is reported. Last, the
odometry source (``frontend.evidence.odometry``, when the frames carry odometry) is combined once
by Yager's rule, as in the DS filter. A group whose support reaches ``threshold`` is decided a loop.

With one source this is the DS filter of ``frontend.evidence.ds_filter`` on calibrated beliefs,
with the source's measured ignorance in place of the fixed 0.25: method ``appearance``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from loopgraph.frontend.evidence.calibration import Calibration
from loopgraph.frontend.evidence.dempster_shafer import (
    NOT_H,
    H,
    MassFunction,
    combine_all,
    combine_yager,
    support,
)
from loopgraph.frontend.evidence.ds_filter import DsFilterConfig, cycle_agreement, odometry_evidence
from loopgraph.frontend.evidence.neighbours import collect_evidence, hypothesis_distances
from loopgraph.frontend.types import LoopDetection, LoopHypothesis

__all__ = [
    "FUSION_KEYS",
    "FusedHypothesis",
    "source_hypotheses",
    "calibration_key",
    "source_evidence",
    "group_hypotheses",
    "representative",
    "fuse_groups",
    "fuse_sources",
    "group_loops",
]

FUSION_KEYS = (
    "fusion_sources", "fusion_conflict", "fusion_odometry_conflict",
    "fused_h", "fused_not_h", "fused_theta", "fused_support", "fused_plausibility",
)  # fmt: skip


@dataclass(frozen=True)
class FusedHypothesis:
    """One group of agreeing hypotheses and its combined evidence.

    Attributes
    ----------
    hypothesis : LoopHypothesis
        The group's ``representative`` (pair and relative pose of its member with the most
        informative constraint), ``score`` = fused support, ``FUSION_KEYS``
        and ``belief_<source>`` / ``support_<source>`` of each member in ``evidence``.
    mass : MassFunction
        The fused masses (odometry included).
    conflict : float
        Conflict ``K`` of the Dempster combination across sources (0 with one member).
    members : tuple of (str, int)
        ``(source, index into that source's hypotheses)`` of each member.
    """

    hypothesis: LoopHypothesis
    mass: MassFunction
    conflict: float
    members: tuple[tuple[str, int], ...]


def source_hypotheses(detections: Iterable[LoopDetection]) -> tuple[list[LoopHypothesis], np.ndarray]:
    """One hypothesis per query of a source: the one it accepted, else its best-scoring candidate.

    A loop accepted late, at a later frame (``LoopDetection.late_accepted``: ``laser-bayes``
    tracking a revisit back), counts as accepted for its own query: it is the method's decision
    about that frame, made when the method could make it.

    Returns the hypotheses in query order and whether the method accepted each, shape (K,), bool
    (its own decision is information the calibration keeps apart: ``calibration_key``).
    """
    detections = list(detections)
    decided: dict[int, list[LoopHypothesis]] = {d.query: list(d.accepted) for d in detections}
    best: dict[int, LoopHypothesis] = {}
    for d in detections:
        if d.candidates:
            best[d.query] = max(d.candidates, key=lambda h: h.score)
        for h in d.late_accepted:
            decided.setdefault(h.query, []).append(h)
    out, accepted = [], []
    for query in sorted(set(decided) | set(best)):
        if decided.get(query):
            out.append(max(decided[query], key=lambda h: h.score))
            accepted.append(True)
        elif query in best:
            out.append(best[query])
            accepted.append(False)
    return out, np.array(accepted, dtype=bool)


def calibration_key(method: str, accepted: bool) -> str:
    """Name of the calibration table of a method's accepted hypotheses or of its other candidates."""
    return f"{method}.{'accepted' if accepted else 'candidate'}"


def source_evidence(
    hypotheses: Sequence[LoopHypothesis],
    accepted: np.ndarray,
    calibration: Calibration,
    config: DsFilterConfig,
    odometry: np.ndarray | None = None,
) -> tuple[np.ndarray, list[MassFunction]]:
    """Calibrated beliefs and masses after neighbour evidence of one source's hypotheses.

    Parameters
    ----------
    hypotheses : sequence of LoopHypothesis, length K
    accepted : ndarray, shape (K,), bool
        Whether the source accepted each (``source_hypotheses``): only those give neighbour
        evidence.
    calibration : Calibration
        The source's score-to-belief maps and measured ignorance.
    config : DsFilterConfig
        ``d_th``, ``rule``, ``cycle_tolerance`` and ``odometry_drift`` are read (``ignorance``
        is the calibration's, the odometry source is combined after the fusion).
    odometry : ndarray, shape (N, 3, 3), optional
        Odometry poses per frame, for the cycle test.

    Returns
    -------
    beliefs : ndarray, shape (K,)
    masses : list of MassFunction, length K
    """
    if not hypotheses:
        return np.zeros(0), []
    pairs = np.array([(h.query, h.match) for h in hypotheses], dtype=np.int64)
    beliefs = calibration.belief([h.score for h in hypotheses], accepted)
    consistent = None
    if odometry is not None:
        consistent = cycle_agreement(list(hypotheses), np.asarray(odometry, dtype=np.float64), config)
    givers = np.flatnonzero(accepted)
    agrees = None if consistent is None else (lambda k, near: consistent(k, givers[near]))
    evidence = collect_evidence(
        pairs,
        beliefs,
        calibration.ignorance,
        config.d_th,
        config.rule,
        sources=(pairs[givers], beliefs[givers]),
        consistent=agrees,
    )
    return beliefs, [e.after for e in evidence]


def group_hypotheses(
    pairs: Mapping[str, np.ndarray], supports: Mapping[str, np.ndarray], tolerance: int
) -> list[tuple[tuple[str, int], ...]]:
    """Groups of hypotheses of different sources within ``tolerance`` frames of each other.

    Greedy, from the highest support down: an ungrouped hypothesis opens a group, and each other
    source adds its ungrouped hypothesis of the same query frame when that one is within
    ``tolerance``, else its ungrouped hypothesis nearest to it (``d_H``, ties to the higher
    support) within ``tolerance``. Same query first: each source answers every query once, so its
    answer for that frame is what it says about the opener's pair; a neighbouring query's answer,
    nearer by ``d_H`` but another frame's, could otherwise take its place and bring that frame's
    masses in (found on synthetic seed 0, where a sure loop was brought under the threshold by
    another query's unaccepted candidate; chosen on the training seeds 10-12, where it was equal
    or better in R@100P, in correct queries kept and in wrong ones kept for the three
    compositions it was checked on, ``docs/benchmarks/fusion.md``).

    Parameters
    ----------
    pairs : mapping of source to ndarray, shape (K_s, 2), int
        ``(query, match)`` of each source's hypotheses.
    supports : mapping of source to ndarray, shape (K_s,)
        Their support after the source's own evidence (the order of the greedy pass).
    tolerance : int
        Largest ``d_H`` [frames] between members of one group.

    Returns
    -------
    list of tuple of (source, index)
        Each group's members, its opener first; every hypothesis is in exactly one group.
    """
    names = list(pairs)
    taken = {s: np.zeros(len(pairs[s]), dtype=bool) for s in names}
    order = sorted(
        ((float(supports[s][k]), i, k) for i, s in enumerate(names) for k in range(len(pairs[s]))),
        key=lambda t: (-t[0], t[1], t[2]),
    )
    groups = []
    for _, i, k in order:
        s = names[i]
        if taken[s][k]:
            continue
        taken[s][k] = True
        members = [(s, k)]
        for other in names:
            if other == s or not len(pairs[other]):
                continue
            both = np.vstack([pairs[s][k : k + 1], pairs[other]])
            d = hypothesis_distances(both, 0)[1:].astype(np.float64)
            d[taken[other]] = np.inf
            d[d > tolerance] = np.inf
            same = np.isfinite(d) & (pairs[other][:, 0] == pairs[s][k, 0])
            if same.any():
                d[~same] = np.inf
            if np.isfinite(d).any():
                best = np.flatnonzero(d == d.min())
                j = int(best[np.argmax(supports[other][best])])
                taken[other][j] = True
                members.append((other, j))
        groups.append(tuple(members))
    return groups


def representative(
    members: Sequence[tuple[str, int]], hypotheses: Mapping[str, Sequence[LoopHypothesis]]
) -> LoopHypothesis:
    """The member whose pair and pose stand for a group.

    Among the members about the opener's query frame, the one whose relative pose is the most
    informative (largest log-determinant of its information; the first, so the opener, on ties);
    a member about another frame only when none of those has a pose. The group is the opener's
    query: a member of a neighbouring query (another source's nearest answer within the
    tolerance) standing for it would leave that frame without a loop, and hand over a second loop
    for a frame that has its own group (2026-12-16: with ``ds-cluster``'s metric poses as
    informative as ``sphere-tsidf``'s, the most informative member of any frame cost
    ``appearance+ds-cluster`` 15 of the 319 truth queries on synthetic seed 0; chosen on the
    training seeds 10-12, ``docs/benchmarks/fusion.md``).
    """

    def information(member: tuple[str, int]) -> float:
        h = hypotheses[member[0]][member[1]]
        if h.information is None or h.T_match_query is None:
            return -np.inf
        sign, logdet = np.linalg.slogdet(np.asarray(h.information))
        return logdet if sign > 0 else -np.inf

    opener = hypotheses[members[0][0]][members[0][1]].query
    own = [m for m in members if hypotheses[m[0]][m[1]].query == opener]
    s, k = max(own, key=information)
    if information((s, k)) == -np.inf:
        s, k = max(members, key=information)
    return hypotheses[s][k]


def fuse_groups(
    groups: Sequence[tuple[tuple[str, int], ...]],
    hypotheses: Mapping[str, Sequence[LoopHypothesis]],
    beliefs: Mapping[str, np.ndarray],
    masses: Mapping[str, Sequence[MassFunction]],
    name: str,
    odometry_masses: Sequence[MassFunction] | None = None,
    source_rule: str = "dempster",
) -> list[FusedHypothesis]:
    """``source_rule`` (Dempster's) over each group's members, then the odometry source by Yager's rule.

    Parameters
    ----------
    groups : from ``group_hypotheses``
    hypotheses, beliefs, masses : mappings of source to per-hypothesis values
        From ``source_evidence``.
    name : str
        Method name the fused hypotheses carry.
    odometry_masses : sequence of MassFunction, optional
        One per group (for its ``representative``'s pair).
    source_rule : {"dempster", "yager"}
        Rule across sources. Yager's moves the conflict of sources that contradict each other to
        ignorance instead of renormalising it away, so such a group cannot reach a high support.

    Returns
    -------
    list of FusedHypothesis, one per group, in the order of ``groups``
    """
    out = []
    for g, members in enumerate(groups):
        combined, conflicts = combine_all([masses[s][k] for s, k in members], source_rule)
        cross = max(conflicts, default=0.0)
        odo_conflict = 0.0
        if odometry_masses is not None:
            combined, odo_conflict = combine_yager(combined, odometry_masses[g])
        base = representative(members, hypotheses)
        spt = float(min(max(support(combined, {H}), 0.0), 1.0))
        evidence = {
            **base.evidence,
            "fusion_sources": float(len(members)), "fusion_conflict": cross,
            "fusion_odometry_conflict": odo_conflict, "fused_h": combined[{H}],
            "fused_not_h": combined[{NOT_H}], "fused_theta": combined.ignorance, "fused_support": spt,
            "fused_plausibility": 1.0 - support(combined, {NOT_H}),
        }  # fmt: skip
        for s, k in members:
            evidence[f"belief_{s}"] = float(beliefs[s][k])
            evidence[f"support_{s}"] = float(support(masses[s][k], {H}))
        fused = dataclasses.replace(base, score=spt, method=name, evidence=evidence)
        out.append(FusedHypothesis(fused, combined, cross, tuple(members)))
    return out


def fuse_sources(
    hypotheses: Mapping[str, Sequence[LoopHypothesis]],
    accepted: Mapping[str, np.ndarray],
    calibrations: Mapping[str, Calibration],
    config: DsFilterConfig,
    tolerance: int,
    name: str,
    odometry: np.ndarray | None = None,
    source_rule: str = "dempster",
) -> list[FusedHypothesis]:
    """The whole fusion (see the module docstring): per-source evidence, groups, Dempster, odometry.

    Parameters
    ----------
    hypotheses, accepted : mappings of source name to its hypotheses and whether it accepted each
        (``source_hypotheses`` of its detections)
    calibrations : mapping of source name to Calibration
    config : DsFilterConfig
        Neighbour and odometry parameters (``ignorance`` unused: each source's is measured).
    tolerance : int
        Frames (``d_H``) within which hypotheses of different sources are one.
    name : str
        Method name of the fused hypotheses.
    odometry : ndarray, shape (N, 3, 3), optional
        Odometry poses per frame; None: images only (no cycle test, no odometry source).
    source_rule : {"dempster", "yager"}
        Rule across sources (``fuse_groups``).

    Returns
    -------
    list of FusedHypothesis, best support first
    """
    use_odometry = odometry is not None and config.odometry_drift > 0
    beliefs, masses, pairs = {}, {}, {}
    for source, hyps in hypotheses.items():
        beliefs[source], masses[source] = source_evidence(
            hyps, accepted[source], calibrations[source], config, odometry if use_odometry else None
        )
        pairs[source] = np.array([(h.query, h.match) for h in hyps], dtype=np.int64).reshape(-1, 2)
    supports = {s: np.array([support(m, {H}) for m in masses[s]]) for s in masses}
    groups = group_hypotheses(pairs, supports, tolerance)
    odometry_masses = None
    if use_odometry and groups:
        poses = np.asarray(odometry, dtype=np.float64)
        positions = poses[:, :2, -1] if poses.ndim == 3 else poses.reshape(-1, 2)
        chosen = [representative(g, hypotheses) for g in groups]
        pairs_of = np.array([(h.query, h.match) for h in chosen], dtype=np.int64)
        odometry_masses = odometry_evidence(pairs_of, positions, config)
    fused = fuse_groups(groups, hypotheses, beliefs, masses, name, odometry_masses, source_rule)
    return sorted(fused, key=lambda f: -f.hypothesis.score)


def group_loops(
    fused: FusedHypothesis, hypotheses: Mapping[str, Sequence[LoopHypothesis]], threshold: float
) -> list[LoopHypothesis]:
    """The loops a decided group hands to the back end: its representative, and the loop of each
    other query frame in it whose member is sure on its own.

    A group joins hypotheses of neighbouring *pairs*: members of different sources may be about
    different query frames (``laser-bayes`` tracks a revisit back to frames before the ones
    ``sphere-tsidf`` recognises). The representative stands for its own query only; another
    member whose own support (``support_<source>``, its source's evidence before the fusion)
    reaches ``threshold`` is a loop the group's decision confirms for its frame, and is handed
    over with the group's fused evidence. A member below the threshold only lends its masses.

    Parameters
    ----------
    fused : FusedHypothesis
        A group from ``fuse_groups``.
    hypotheses : mapping of source to its hypotheses
        Those ``fused.members`` index into.
    threshold : float
        Least own support of a member handed over besides the representative.

    Returns
    -------
    list of LoopHypothesis
        The representative first, then one per other query frame (its most informative sure
        member), each with the group's ``score`` and fused evidence and a pose.
    """
    head = fused.hypothesis
    fused_keys = {
        k: v for k, v in head.evidence.items() if k in FUSION_KEYS or k.startswith(("belief_", "support_"))
    }
    by_query: dict[int, list[tuple[str, int]]] = {}
    for s, k in fused.members:
        h = hypotheses[s][k]
        sure = head.evidence.get(f"support_{s}", 0.0) >= threshold
        if h.query != head.query and sure and h.T_match_query is not None:
            by_query.setdefault(h.query, []).append((s, k))
    loops = [head]
    for query in sorted(by_query):
        h = representative(by_query[query], hypotheses)
        evidence = {**h.evidence, **fused_keys}
        loops.append(dataclasses.replace(h, score=head.score, method=head.method, evidence=evidence))
    return loops
