"""Revisit bookkeeping of method ``laser-bayes``: sequence checks, partners and tracking (issue 20).

A verified match (``Match``: query slot, match slot, ``T_match_query`` and its hypothesis) is a
constraint only when the sequence agrees with it: it closes a consistent cycle with another
verified match of the last ``consistency_window`` queries (``judge``). A confirmed revisit is then
followed scan by scan where the last accepted loop and the odometry predict the query
(``track_prediction``, ``keep_tracked``). The state these share is ``Revisits``; the cycle test is
passed in as a function of two matches (``verification.cycle_chi2`` on the method's odometry).
Slots index the method's stored scans.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy.stats import chi2

from loopgraph.frontend.geometry import relative
from loopgraph.frontend.types import LoopHypothesis

__all__ = [
    "CYCLE_GATE",
    "SPAN_FLOOR",
    "Match",
    "Revisits",
    "back_anchor",
    "back_queries",
    "judge",
    "keep_back",
    "keep_tracked",
    "partners",
    "track_prediction",
]

# scans since the anchor below which the tracking's target span stays 4 x 10 slots (the reach
# of the third session's default window) with span_from_anchor
SPAN_FLOOR = 10
# chi-square bound (3 DoF, 0.99) of the cycle test between two matches
CYCLE_GATE = float(chi2.ppf(0.99, 3))

# cycle_chi2(first, second): chi-square of the cycle two (query slot, match slot, T) triples close
CycleTest = Callable[[tuple, tuple], float]


class Match(NamedTuple):
    """One ICP-verified match: the query's and the matched scan's slots, the pose, its hypothesis."""

    query: int
    match: int
    T_match_query: np.ndarray
    hypothesis: LoopHypothesis

    @property
    def triple(self) -> tuple[int, int, np.ndarray]:
        """``(query slot, match slot, T_match_query)``, the cycle test's view of the match."""
        return self.query, self.match, self.T_match_query


@dataclass
class Revisits:
    """What the sequence checks remember between scans.

    Attributes
    ----------
    verified : list of Match
        Verified matches of the last ``consistency_window`` queries, oldest first.
    accepted_pairs : set of (int, int)
        ``(query index, match index)`` of every accepted loop (a pair is accepted once).
    last_accepted : Match or None
        The latest accepted loop, the anchor of the tracking.
    by_query : dict of int to Match
        The latest accepted loop of every query slot that has one.
    tried_back : set of int
        Query slots already tracked back to (each is tried once).
    """

    verified: list[Match] = field(default_factory=list)
    accepted_pairs: set[tuple[int, int]] = field(default_factory=set)
    last_accepted: Match | None = None
    by_query: dict[int, Match] = field(default_factory=dict)
    tried_back: set[int] = field(default_factory=set)

    def remember(self, match: Match, window: int) -> None:
        """Add ``match`` to the verified matches, forgetting those older than ``window`` queries."""
        self.verified = [v for v in self.verified if match.query - v.query <= window] + [match]

    def accept(self, match: Match) -> bool:
        """Mark ``match``'s pair accepted; False when it already was."""
        key = (match.hypothesis.query, match.hypothesis.match)
        if key in self.accepted_pairs:
            return False
        self.accepted_pairs.add(key)
        self.by_query[match.query] = match
        return True


def partners(state: Revisits, match: Match, cycle: CycleTest, window: int) -> list[Match]:
    """Verified matches of the last ``window`` queries (before ``match``'s) that ``match`` agrees with."""
    recent = [v for v in state.verified if 0 < match.query - v.query <= window]
    return [v for v in recent if cycle(v.triple, match.triple) <= CYCLE_GATE]


def judge(
    state: Revisits, match: Match, cycle: CycleTest, window: int, accept_partners: bool
) -> list[LoopHypothesis] | None:
    """Accept a verified match when the sequence agrees with it.

    The match joins the recent verified matches; it is accepted when it closes a consistent
    cycle with one of them (``window`` queries back; always when ``window`` is 0), and with
    ``accept_partners`` so is every such partner not yet accepted (the first verified match of a
    revisit, which had nothing to agree with when it was made).

    Returns
    -------
    list of LoopHypothesis or None
        The hypotheses newly accepted (partners first), or None when the match is not accepted.
    """
    found = partners(state, match, cycle, window) if window else []
    state.remember(match, window)
    if window and not found:
        return None
    accepted = [v.hypothesis for v in ([*found] if accept_partners else []) + [match] if state.accept(v)]
    state.last_accepted = match
    return accepted


def track_prediction(
    last: Match | None,
    odometry: list[np.ndarray | None],
    slot_now: int,
    n_mapped: int,
    window: int,
    max_translation: float,
    targets: int = 1,
    span_from_anchor: bool = False,
) -> list[tuple[int, np.ndarray]]:
    """Target scans and initial poses of the tracking step for the query in ``slot_now``.

    Within ``window`` scans of the accepted loop ``last = (q, m, T_m_q)`` (after it, or before it
    when tracking back), the query is predicted in the frame of ``m`` by the odometry between
    ``q`` and the query (accurate over a short stretch); the targets are the ``targets`` mapped
    scans (slots below ``n_mapped``, within ``4 window`` slots of ``m``, or with
    ``span_from_anchor`` within 4 slots per slot between ``q`` and the query, at least
    ``4 SPAN_FLOOR``) nearest that
    prediction by the odometry around ``m``, nearest first. The odometry between ``m`` and a
    target drifts too: a long window searched in full takes targets of another pass whose
    predicted pose is off by that drift.

    Parameters
    ----------
    odometry : list of (3, 3) ndarray or None
        Planar odometry pose of every stored scan.
    max_translation : float
        Largest distance of the prediction from a target scan [m]; farther ones are left out.
    targets : int
        Most targets returned.

    Returns
    -------
    list of (int, (3, 3) ndarray)
        Target slot and ``T_target_query``, the ICP start, per target; empty when nothing is
        tracked.
    """
    if window == 0 or last is None or not 0 < abs(slot_now - last.query) <= window:
        return []
    q0, m0, T0 = last.triple
    if any(odometry[k] is None for k in (q0, m0, slot_now)):
        return []
    T_m0_now = T0 @ relative(odometry[q0], odometry[slot_now])
    # the mapped scans around m0 (four per tracked scan either way) that have odometry
    reach = 4 * (max(abs(slot_now - q0), SPAN_FLOOR) if span_from_anchor else window)
    span = np.arange(max(0, m0 - reach), min(n_mapped, m0 + reach + 1))
    span = np.asarray([k for k in span if odometry[k] is not None], dtype=int)
    if len(span) == 0:
        return []
    T_m0_s = relative(odometry[m0], np.asarray([odometry[k] for k in span]))
    offsets = np.linalg.norm(T_m0_s[:, :2, 2] - T_m0_now[:2, 2], axis=1)
    nearest = np.argsort(offsets, kind="stable")[:targets]
    return [(int(span[k]), relative(T_m0_s[k], T_m0_now)) for k in nearest if offsets[k] <= max_translation]


def keep_tracked(state: Revisits, match: Match, cycle: CycleTest, window: int) -> bool:
    """Accept a tracked match when it closes a consistent cycle with the last accepted loop.

    The tracked match then joins the verified matches (``window`` queries back) and becomes the
    new anchor of the tracking.
    """
    if state.last_accepted is None or cycle(state.last_accepted.triple, match.triple) > CYCLE_GATE:
        return False
    state.remember(match, window)
    state.accept(match)
    state.last_accepted = match
    return True


def back_queries(state: Revisits, slot_now: int, window: int) -> list[int]:
    """Query slots before ``slot_now`` to track back from its loops, nearest first.

    From an accepted ``slot_now`` the walk goes back over the slots without a loop, at most
    ``window`` slots beyond the nearest accepted loop after them (the anchor, ``back_anchor``),
    and returns at most ``window`` of them. Slots that have a loop are passed over (they are
    anchors themselves); a slot in ``state.tried_back`` ends the walk (it was tried from the same
    revisit before).
    """
    if window == 0 or slot_now not in state.by_query:
        return []
    out, anchor = [], slot_now
    for k in range(slot_now - 1, -1, -1):
        if k in state.by_query:
            anchor = k
        elif k in state.tried_back or anchor - k > window or len(out) == window:
            break
        else:
            out.append(k)
    return out


def back_anchor(state: Revisits, slot: int) -> Match:
    """The accepted loop of the nearest query after ``slot`` (``back_queries`` ensures one)."""
    k = slot + 1
    while k not in state.by_query:
        k += 1
    return state.by_query[k]


def keep_back(state: Revisits, anchor: Match, match: Match, cycle: CycleTest) -> bool:
    """Accept a match tracked back from ``anchor`` when the cycle they close is consistent.

    It becomes the anchor of the queries before it; the forward tracking and the verified
    matches of the sequence check are left as they are (they look ahead, this looks back).
    """
    if cycle(anchor.triple, match.triple) > CYCLE_GATE:
        return False
    return state.accept(match)
