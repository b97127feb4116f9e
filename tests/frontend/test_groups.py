"""Group selection among decided hypotheses (frontend/evidence/groups.py), by hand and on a retraced line."""

import numpy as np
import pytest

from loopgraph.frontend.evidence.ds_filter import DsFilterConfig, ds_filter
from loopgraph.frontend.evidence.groups import (
    consistency_edges,
    joined_groups,
    offset_deviations,
    select_groups,
    selected_groups,
)
from tests.frontend.retraced_line import identity_loop, retraced_line


def test_the_larger_of_two_opposed_groups_is_kept_and_an_unopposed_one_too():
    # groups {0, 1, 2}, {3, 4} and {5}; 2 opposes 3
    agree = np.array([[0, 1], [1, 2], [3, 4]])
    kept, size = select_groups(6, agree, np.array([[2, 3]]))
    np.testing.assert_array_equal(kept, [True, True, True, False, False, True])
    np.testing.assert_array_equal(size, [3, 3, 3, 2, 2, 1])
    # an opposition inside one group (agreeing through a chain) removes nothing
    kept, _ = select_groups(3, np.array([[0, 1], [1, 2]]), np.array([[0, 2]]))
    assert kept.all()


def test_edges_need_the_test_to_hold_from_both_ends():
    pairs = np.array([[100, 10], [101, 11], [102, 12]])

    # 0 and 2 are neighbours (d_H = 4); 2 rejects 0 while 0 accepts 2
    def consistent(k, near):
        return np.array([not (k == 2 and j == 0) for j in near])

    agree, oppose = consistency_edges(pairs, 4.0, consistent)
    np.testing.assert_array_equal(agree, [[0, 1], [1, 2]])
    np.testing.assert_array_equal(oppose, [[0, 2]])
    # without a test every hypothesis is kept, each its own group
    kept, size = selected_groups(pairs, 4.0, None)
    assert kept.all() and (size == 1).all()


def test_a_shifted_copy_of_a_revisit_is_dropped_and_the_revisit_kept():
    # The revisit (200 + i, i), i = 30..59, and, as the robot enters it, queries 200 + i for
    # i = 18..29 matched 17 frames (5.1 m) short: a copy that agrees with itself (its cycles close)
    # and with none of the true loops, as fs proposes when a corridor is entered again. 60 m
    # driven between the passes: the odometry source allows 9 m, so only the cycles tell.
    poses = retraced_line(frames=200)
    true = [identity_loop(200 + i, i) for i in range(30, 60)]
    shifted = [identity_loop(200 + i, i - 17, 0.995) for i in range(18, 30)]
    hypotheses = true + shifted
    without = ds_filter(hypotheses, DsFilterConfig(group_selection=False), poses).passed
    ours = ds_filter(hypotheses, DsFilterConfig(), poses).passed
    assert without[len(true) :].sum() >= 6  # neighbour evidence alone lets the copy through
    assert not ours[len(true) :].any()
    np.testing.assert_array_equal(ours[: len(true)], without[: len(true)])
    assert ours[: len(true)].sum() >= 25
    # without odometry poses there is no cycle test and nothing to select: the filter is unchanged
    positions = poses[:, :2, 2]
    np.testing.assert_array_equal(
        ds_filter(hypotheses, DsFilterConfig(), positions).passed,
        ds_filter(hypotheses, DsFilterConfig(group_selection=False), positions).passed,
    )


def test_offset_deviation_is_the_distance_from_the_groups_consensus():
    # The revisit (60 + i, i), i = 10..29, and query 80 claimed at frame 16: 4 frames (1.2 m) short.
    # The second pass's odometry has drifted 3 m sideways: every true loop sees the same offset,
    # so their deviations are 0, and the near miss's is its 1.2 m, whatever the drift.
    poses = retraced_line()
    poses[60:, 1, 2] += 3.0
    pairs = np.array([(60 + i, i) for i in range(10, 30)] + [(80, 16)])
    relative = np.tile(np.eye(3), (len(pairs), 1, 1))  # "same place": the true pose of the revisit
    label = np.zeros(len(pairs), dtype=int)
    deviation = offset_deviations(pairs, relative, poses, label, 20.0)
    np.testing.assert_allclose(deviation[:-1], 0.0, atol=1e-9)
    np.testing.assert_allclose(deviation[-1], 1.2, atol=1e-9)
    # a loop alone in its group has no voter
    label[-1] = 1
    assert np.isnan(offset_deviations(pairs, relative, poses, label, 20.0)[-1])


def test_a_near_miss_the_cycle_test_lets_through_is_dropped_by_the_offset_consensus():
    # With a drift allowance wide enough (cycle_tolerance 1.5 m) the near miss (80, 16), 1.2 m
    # short, agrees with every true neighbour pairwise and joins their group; measured against
    # the group's median offset it is 1.2 m out, beyond offset_tolerance (1 m).
    poses = retraced_line()
    true = [identity_loop(60 + i, i) for i in range(10, 30)]
    hypotheses = true + [identity_loop(80, 16)]
    wide = DsFilterConfig(cycle_tolerance=1.5, offset_tolerance=None)
    without = ds_filter(hypotheses, wide, poses).passed
    ours = ds_filter(hypotheses, DsFilterConfig(cycle_tolerance=1.5, offset_tolerance=1.0), poses).passed
    assert without[-1] and not ours[-1]
    np.testing.assert_array_equal(ours[:-1], without[:-1])
    assert ours[:-1].sum() >= 16
    # at 1.3 m it is inside the tolerance and stays
    assert ds_filter(hypotheses, DsFilterConfig(cycle_tolerance=1.5, offset_tolerance=1.3), poses).passed[-1]
    with pytest.raises(ValueError, match="offset_tolerance"):
        DsFilterConfig(offset_tolerance=0.0)


def test_a_revisits_last_loop_with_little_evidence_joins_the_kept_group_it_agrees_with():
    # The revisit (60 + i, i), i = 10..21, and its last loop (90, 30) after a gap of 9 frames: its
    # neighbours are almost d_th away (eq. 5 weight 0.01), so its support stays near its own
    # 0.75 x 0.99 and it misses the threshold, although every neighbour agrees with it.
    poses = retraced_line()
    true = [identity_loop(60 + i, i) for i in range(10, 22)]
    last = identity_loop(90, 30)
    alone = ds_filter(true + [last], DsFilterConfig(), poses)
    assert alone.passed[:-1].all() and not alone.passed[-1]
    assert alone.evidence[-1].support < 0.8
    joined = ds_filter(true + [last], DsFilterConfig(join_groups=True), poses)
    assert joined.passed.all()
    assert joined.kept[-1].score == pytest.approx(alone.evidence[-1].support)  # its support, below 0.9
    # 1.8 m short instead (frame 24): the cycle with (81, 21) misses by 1.8 m > 0.75 + 0.15 x 3.6 m
    # driven, so it opposes the group and stays out
    assert not ds_filter(true + [identity_loop(90, 24)], DsFilterConfig(join_groups=True), poses).passed[-1]
    # 1.2 m short (frame 26): the cycles close within the allowance, so it joins, and the offset
    # consensus (all members say 0 m, it says 1.2 m) drops it, as any member that far out
    short = true + [identity_loop(90, 26)]
    assert ds_filter(short, DsFilterConfig(join_groups=True, offset_tolerance=None), poses).passed[-1]
    assert not ds_filter(short, DsFilterConfig(join_groups=True), poses).passed[-1]
    # a hypothesis with no kept neighbour has no group to join
    assert not ds_filter(true + [identity_loop(115, 55)], DsFilterConfig(join_groups=True), poses).passed[-1]


def test_joined_groups_needs_one_group_and_no_opposition():
    kept = np.array([True, True, True, False, False, False])
    label = np.array([0, 0, 1, -1, -1, -1])
    # 3 agrees with group 0 only; 4 with groups 0 and 1; 5 agrees with 0 but opposes 2
    agree = np.array([[0, 3], [1, 3], [1, 4], [2, 4], [0, 5]])
    oppose = np.array([[2, 5]])
    joined = joined_groups(kept, ~kept, agree, oppose, label)
    np.testing.assert_array_equal(joined, [-1, -1, -1, 0, -1, -1])
