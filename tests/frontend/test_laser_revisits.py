"""The revisit bookkeeping of laser-bayes (frontend.laser.revisits) on hand-made matches."""

import numpy as np

from loopgraph.frontend.geometry import se2
from loopgraph.frontend.laser.revisits import (
    Match,
    Revisits,
    back_anchor,
    back_queries,
    judge,
    keep_back,
    keep_tracked,
    track_prediction,
)
from loopgraph.frontend.types import LoopHypothesis


def _match(query: int, match: int, dx: float = 0.0) -> Match:
    T = se2(dx, 0.0, 0.0)
    return Match(query, match, T, LoopHypothesis(query, match, 0.5, "laser-bayes", {}, T, np.eye(3)))


def _slid(first, second) -> float:
    """A cycle test that only looks at the x offset difference of the two poses (chi-square units)."""
    return 100.0 * abs(first[2][0, 2] - second[2][0, 2])


def test_judge_waits_for_an_agreeing_successor_and_accepts_its_partner():
    state = Revisits()
    assert judge(state, _match(100, 10), _slid, 10, True) is None  # nothing to agree with yet
    assert judge(state, _match(101, 11, dx=1.0), _slid, 10, True) is None  # disagrees
    accepted = judge(state, _match(102, 12), _slid, 10, True)
    assert [(h.query, h.match) for h in accepted] == [(100, 10), (102, 12)]
    assert state.last_accepted.query == 102 and set(state.by_query) == {100, 102}
    # a pair is accepted once
    assert [(h.query, h.match) for h in judge(state, _match(103, 13), _slid, 10, True)] == [(103, 13)]
    # without partners only the match itself
    alone = Revisits()
    judge(alone, _match(100, 10), _slid, 10, False)
    assert [(h.query, h.match) for h in judge(alone, _match(102, 12), _slid, 10, False)] == [(102, 12)]
    # the window forgets old matches
    old = Revisits()
    judge(old, _match(100, 10), _slid, 10, True)
    assert judge(old, _match(111, 21), _slid, 10, True) is None


def test_track_prediction_follows_the_odometry_from_the_anchor():
    # straight line, 0.5 m per scan; the revisit at slot 100 matches slot 10 with an offset 0.2 m
    odometry = [se2(0.5 * k, 0.0, 0.0) for k in range(120)]
    anchor = _match(100, 10, dx=0.2)
    [(slot, T)] = track_prediction(anchor, odometry, 103, 60, 10, 3.0)
    # predicted 1.5 + 0.2 m past slot 10: the nearest mapped scan is 13, 0.2 m behind the query
    assert slot == 13 and np.allclose(T, se2(0.2, 0.0, 0.0))
    [(slot, T)] = track_prediction(anchor, odometry, 97, 40, 10, 3.0)  # back: slot 97 -> 7
    assert slot == 7 and np.allclose(T, se2(0.2, 0.0, 0.0))
    # three targets, nearest first: 13 (0.2 m), 14 (0.3 m), 12 (0.7 m)
    three = track_prediction(anchor, odometry, 103, 60, 10, 3.0, targets=3)
    assert [k for k, _ in three] == [13, 14, 12] and np.allclose(three[1][1], se2(-0.3, 0.0, 0.0))
    assert len(track_prediction(anchor, odometry, 103, 60, 10, 0.5, targets=3)) == 2  # 0.5 m radius
    assert track_prediction(anchor, odometry, 111, 60, 10, 3.0) == []  # outside the window
    assert track_prediction(anchor, odometry, 103, 60, 0, 3.0) == []  # tracking off
    assert track_prediction(None, odometry, 103, 60, 10, 3.0) == []


def test_back_queries_walk_back_from_a_new_revisit_over_accepted_slots():
    state = Revisits()
    for q in (90, 100, 103):
        state.accept(_match(q, q - 90))
    # from 103: 102, 101 have no loop, 100 has one (the anchor of 99..90), at most 10 slots
    assert back_queries(state, 103, 10) == [102, 101, 99, 98, 97, 96, 95, 94, 93, 92]
    assert back_queries(state, 103, 3) == [102, 101, 99]
    assert back_anchor(state, 101).query == 103 and back_anchor(state, 99).query == 100
    state.tried_back.update([102, 101])
    state.accept(_match(104, 14))
    assert back_queries(state, 104, 10) == []  # 103 has a loop, 102 was tried from 103
    assert back_queries(state, 105, 10) == []  # 105 has none
    assert back_queries(state, 103, 0) == []
    state.accept(_match(102, 12))  # a success is an anchor: the walk goes on from it
    assert back_queries(state, 104, 10) == []  # ... but 101 was tried
    state.tried_back.discard(101)
    assert back_queries(state, 104, 2) == [101, 99]


def test_keep_back_and_keep_tracked_need_a_consistent_cycle():
    state = Revisits()
    judge(state, _match(100, 10), _slid, 10, True)
    judge(state, _match(101, 11), _slid, 10, True)
    anchor = state.by_query[100]
    assert not keep_back(state, anchor, _match(99, 9, dx=0.5), _slid)
    assert keep_back(state, anchor, _match(99, 9), _slid) and 99 in state.by_query
    assert state.last_accepted.query == 101  # tracking back leaves the forward anchor
    assert not keep_back(state, anchor, _match(99, 9), _slid)  # accepted once
    assert not keep_tracked(state, _match(102, 12, dx=0.5), _slid, 10)
    assert keep_tracked(state, _match(102, 12), _slid, 10) and state.last_accepted.query == 102


def test_track_prediction_near_the_anchor_leaves_out_targets_of_another_pass():
    # the odometry runs along x; slots 50-59 are a second pass of the stretch of slots 0-9, whose
    # odometry drifted 0.3 m: by the odometry the second pass lies nearer the prediction
    odometry = [se2(0.5 * k, 0.0, 0.0) for k in range(50)]
    odometry += [se2(0.5 * (k - 50) + 0.3, 0.0, 0.0) for k in range(50, 60)]
    odometry += [se2(0.5 * k, 5.0, 0.0) for k in range(60, 200)]
    anchor = _match(150, 4, dx=0.3)  # the query 150 was 0.3 m ahead of slot 4
    # query 151 is predicted 0.8 m ahead of slot 4: slot 55 lies 0.0 m off, slot 6 0.2 m
    [(far, _)] = track_prediction(anchor, odometry, 151, 120, 30, 3.0)  # 4 x 30 slots around 4
    [(near, T)] = track_prediction(anchor, odometry, 151, 120, 30, 3.0, span_from_anchor=True)
    # one scan after the anchor the span is the floor, 4 x 10 slots: slot 55 is outside it
    assert far == 55 and near == 6 and np.allclose(T, se2(-0.2, 0.0, 0.0))
