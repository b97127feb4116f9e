"""Group selection among decided hypotheses (frontend/evidence/groups.py), by hand and on a retraced line."""

import numpy as np

from loopgraph.frontend.evidence.ds_filter import DsFilterConfig, ds_filter
from loopgraph.frontend.evidence.groups import consistency_edges, select_groups, selected_groups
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
