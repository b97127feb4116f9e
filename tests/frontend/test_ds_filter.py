"""Neighbour evidence (eqs. 5-7) and the Dempster-Shafer filter stage on small, hand-checked cases."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from loopgraph.frontend.evidence.ds_filter import MASS_KEYS, DsFilterConfig, beliefs, ds_filter
from loopgraph.frontend.evidence.neighbours import collect_evidence, hypothesis_distances, neighbour_weight
from loopgraph.frontend.types import LoopHypothesis
from tests.frontend.retraced_line import identity_loop, retraced_line


def _hyp(query, match, score):
    return LoopHypothesis(query, match, score, "test", {"distance": 1.0})


def test_neighbour_weight_is_eq_5():
    xi = neighbour_weight(np.array([0.0, 5.0, 10.0, 11.0]), 10.0)
    np.testing.assert_allclose(xi, [1.0, 1.0 - np.sin(np.pi / 4), 0.0, 0.0], atol=1e-12)
    with pytest.raises(ValueError, match="d_th"):
        neighbour_weight(1.0, 0.0)


def test_hypothesis_distance_sums_both_ends():
    pairs = np.array([[100, 10], [103, 12], [300, 200]])
    np.testing.assert_array_equal(hypothesis_distances(pairs, 0), [0, 5, 390])


def test_isolated_hypothesis_keeps_its_initial_masses():
    (ev,) = collect_evidence(np.array([[100, 10]]), np.array([0.8]), 0.25, 10.0)
    assert ev.neighbours == 0
    assert ev.support == pytest.approx(0.6) and ev.plausibility == pytest.approx(0.85)
    assert ev.after[{"H"}] == ev.before[{"H"}]


def test_one_neighbour_by_hand():
    # a at (100, 10) s 0.8; b at (101, 11), d_H = 2, d_th = 10: xi = 1 - sin(pi / 10)
    xi = 1 - np.sin(np.pi / 10)
    ev = collect_evidence(np.array([[100, 10], [101, 11]]), np.array([0.8, 0.6]), 0.25, 10.0)[0]
    a = {"H": 0.6, "N": 0.15, "T": 0.25}
    b = {"H": 0.6 * xi, "N": 0.4 * xi, "T": 1 - xi}
    k = a["H"] * b["N"] + a["N"] * b["H"]
    h = (a["H"] * b["H"] + a["H"] * b["T"] + a["T"] * b["H"]) / (1 - k)
    assert ev.neighbours == 1 and ev.conflict == pytest.approx(k)
    assert ev.support == pytest.approx(h)


@settings(max_examples=100, deadline=None)
@given(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.integers(0, 30))
def test_support_rises_with_the_neighbours_similarity(s_a, s_low, s_high, offset):
    # Dempster on {H, notH}: a neighbour sure of H (s = 1) never lowers support, and a more similar
    # neighbour never gives less support than a less similar one at the same distance
    s_low, s_high = min(s_low, s_high), max(s_low, s_high)
    pairs = np.array([[100, 10], [100 + offset, 10 + offset]])
    alone = collect_evidence(pairs[:1], np.array([s_a]), 0.25, 20.0)[0].support
    sure, low, high = (collect_evidence(pairs, np.array([s_a, s]), 0.25, 20.0)[0].support
                       for s in (1.0, s_low, s_high))  # fmt: skip
    assert sure >= alone - 1e-12 and high >= low - 1e-12


def test_filter_keeps_a_confirmed_run_and_drops_isolated_look_alikes():
    run = [_hyp(200 + k, 20 + k, 0.9) for k in range(8)]  # a revisit: consecutive frames match
    isolated = [_hyp(400, 100, 0.99), _hyp(500, 300, 0.95)]  # look-alikes, no neighbours
    result = ds_filter(run + isolated, DsFilterConfig(ignorance=0.25, d_th=10.0, threshold=0.9))
    assert [(h.query, h.match) for h in result.kept] == [(h.query, h.match) for h in run]
    assert result.passed.tolist() == [True] * 8 + [False, False]
    # the isolated ones keep their own masses: support 0.75 * score, below the threshold
    assert result.evidence[8].support == pytest.approx(0.75 * 0.99)
    for h, ev in zip(result.kept, result.evidence, strict=False):
        assert h.score == pytest.approx(ev.support) and h.score >= 0.9
        assert set(MASS_KEYS) <= set(h.evidence) and h.evidence["distance"] == 1.0
        assert h.evidence["ds_after_h"] > h.evidence["ds_before_h"]


def test_yager_rule_is_more_cautious_under_conflict():
    hyps = [_hyp(200, 20, 0.9), _hyp(201, 21, 0.1), _hyp(202, 22, 0.1)]
    dempster = ds_filter(hyps, DsFilterConfig(threshold=0.0)).evidence[0]
    yager = ds_filter(hyps, DsFilterConfig(threshold=0.0, rule="yager")).evidence[0]
    assert dempster.conflict > 0 and yager.after.ignorance > dempster.after.ignorance


def test_score_floor_rescales_and_config_checks():
    np.testing.assert_allclose(beliefs([0.98, 0.99, 1.0, 0.5], 0.98), [0.0, 0.5, 1.0, 0.0], atol=1e-12)
    assert ds_filter([]).kept == ()
    bad_options = (
        {"ignorance": 1.5},
        {"d_th": 0.0},
        {"threshold": -0.1},
        {"rule": "mean"},
        {"belief": ""},
        {"score_floor": 1.0},
    )
    for bad in bad_options:
        with pytest.raises(ValueError):
            DsFilterConfig(**bad)


def test_separate_sources_give_the_evidence_and_the_hypothesis_itself_is_skipped():
    pairs = np.array([[100, 10]])
    sources = (np.array([[100, 10], [101, 11], [300, 200]]), np.array([0.1, 0.9, 0.9]))
    (ev,) = collect_evidence(pairs, np.array([0.8]), 0.25, 10.0, sources=sources)
    assert ev.neighbours == 1  # itself skipped (its own 0.1 would be double-counted), far one ignored
    (alone,) = collect_evidence(pairs, np.array([0.8]), 0.25, 10.0)
    assert ev.support > alone.support


def test_cycle_gap_is_zero_for_true_loops_and_the_spacing_for_a_near_miss():
    from loopgraph.frontend.evidence.odometry import cycle_gaps

    poses = retraced_line()
    pairs = np.array([[80, 20], [85, 25], [85, 20]])  # two true revisits, then 85 claimed at frame 20
    relative = np.tile(np.eye(3), (3, 1, 1))
    np.testing.assert_allclose(cycle_gaps(poses, pairs, relative, 0, np.array([1])), [0.0], atol=1e-12)
    # 85 is 5 frames (1.5 m) past 20: the cycle through the true loop (85, 25) misses by 1.5 m
    np.testing.assert_allclose(cycle_gaps(poses, pairs, relative, 2, np.array([1, 0])), [1.5, 1.5], atol=1e-9)


def test_near_misses_beside_a_true_revisit_are_rejected_by_the_cycle_test():
    # A revisit (60 + i, i) for i = 10..29, and queries 85..90 all matched to frame 20 (1.5-3 m off,
    # beyond the truth's 1.5 m), as fs proposes beside true revisits: eq. 5 alone lets them borrow
    # the revisit's support.
    poses = retraced_line()
    true = [identity_loop(60 + i, i) for i in range(10, 30)]
    misses = [identity_loop(q, 20) for q in range(85, 91)]
    hypotheses = true + misses
    paper = ds_filter(hypotheses, DsFilterConfig(cycle_tolerance=None), poses).passed
    ours = ds_filter(hypotheses, DsFilterConfig(), poses).passed
    assert paper[len(true) :].sum() >= 4  # the paper's evidence keeps most near misses
    assert not ours[len(true) :].any()  # the cycle test rejects all of them
    assert ours[: len(true)].sum() >= paper[: len(true)].sum() - 2  # and keeps the revisit
    assert ours[: len(true)].sum() >= 16
    # without relative poses the test cannot run and the filter is the paper's
    bare = [LoopHypothesis(h.query, h.match, h.score, "test") for h in hypotheses]
    np.testing.assert_array_equal(ds_filter(bare, DsFilterConfig(), poses).passed, paper)


def test_cycle_tolerance_must_be_a_distance():
    with pytest.raises(ValueError, match="cycle_tolerance"):
        DsFilterConfig(cycle_tolerance=-1.0)


def test_belief_from_an_evidence_entry_when_the_score_is_no_belief():
    # A revisit whose loops score ~0 (as laser-bayes's node posterior does for tracked loops) but
    # whose scans fit well: with the score as belief every neighbour is evidence against and
    # nothing passes; with the fit as belief the revisit passes, and a badly fitting run does not.
    poses = retraced_line()
    good = [LoopHypothesis(60 + i, i, 1e-4, "test", {"fit": 0.97}, np.eye(3)) for i in range(10, 30)]
    poor = [LoopHypothesis(60 + i, i, 1e-4, "test", {"fit": 0.3}, np.eye(3)) for i in range(32, 50)]
    hypotheses = good + poor
    assert not ds_filter(hypotheses, DsFilterConfig(), poses).passed.any()
    passed = ds_filter(hypotheses, DsFilterConfig(belief="fit"), poses).passed
    assert passed[: len(good)].sum() >= 16 and not passed[len(good) :].any()
    with pytest.raises(ValueError, match=r"'inliers'.*\(70, 10\).*it has: fit"):
        ds_filter(hypotheses, DsFilterConfig(belief="inliers"), poses)
    # "auto" (the default) reads the belief a method states in evidence["belief"], else the score
    stated = [dataclasses.replace(h, evidence={"belief": h.evidence["fit"]}) for h in hypotheses]
    np.testing.assert_array_equal(ds_filter(stated, DsFilterConfig(), poses).passed, passed)
    assert not ds_filter(stated, DsFilterConfig(belief="score"), poses).passed.any()


def test_heading_source_rejects_a_loop_rotated_against_the_odometry():
    # Two identical passes along x (60 frames of 0.3 m), then the robot stands 15 frames at frame
    # 40's place. Identity loops along the revisit agree with the odometry's heading; the standing
    # frames all matched to frame 40 rotated by 90 deg (a junction matched the wrong way round)
    # agree with each other (their cycles close) and their positions with the odometry: only
    # the heading contradicts them.
    from loopgraph.frontend.evidence.odometry import heading_gaps, odometry_mass

    poses = np.concatenate([retraced_line(), np.repeat(retraced_line()[40:41], 15, axis=0)])
    turned = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    true = [identity_loop(60 + i, i) for i in range(10, 30)]
    rotated = [LoopHypothesis(120 + k, 40, 0.99, "test", T_match_query=turned) for k in range(15)]
    pairs = np.array([(h.query, h.match) for h in true + rotated])
    relative = np.stack([h.T_match_query for h in true + rotated])
    gaps = heading_gaps(poses, pairs, relative)
    np.testing.assert_allclose(gaps, [0.0] * len(true) + [np.pi / 2] * len(rotated), atol=1e-12)
    # the mass by hand: sigma_theta = max(0.2, 0.012 * 18) = 0.216 rad
    mass = odometry_mass(0.0, 18.0, heading_gap=np.pi / 2, heading_rate=0.012)
    assert mass[{"notH"}] == pytest.approx(1.0 - np.exp(-0.5 * (np.pi / 2 / 0.216) ** 2))
    assert odometry_mass(0.0, 18.0, heading_gap=np.pi / 2)[{"notH"}] == 0.0  # heading_rate 0: positions only
    off = ds_filter(true + rotated, DsFilterConfig(heading_drift=0.0), poses).passed
    on = ds_filter(true + rotated, DsFilterConfig(heading_drift=0.012), poses).passed
    assert off[len(true) :].sum() >= 10 and not on[len(true) :].any()
    np.testing.assert_array_equal(on[: len(true)], off[: len(true)])


def test_the_default_heading_source_rejects_a_reversed_revisit_matched_the_same_way_round():
    # 60 frames out along x, 60 back (heading pi), then the robot stands 15 frames at frame 85's
    # place. The true loops of the way back carry the odometry's half turn; the standing frames
    # were all matched to frame 34 "same place, same heading" (a Fourier-signature phase that
    # flips on a symmetric corridor: synthetic seed 2's frames 548-555). They agree with each
    # other and with the odometry's positions: only the heading contradicts them, by pi over
    # ~15 m of path (sigma_theta = 0.05 rad/m x 15 m).
    poses = np.tile(np.eye(3), (135, 1, 1))
    poses[:60, 0, 2] = np.arange(60) * 0.3
    poses[60:120, 0, 2] = (59 - np.arange(60)) * 0.3
    poses[60:, :2, :2] = [[-1.0, 0.0], [0.0, -1.0]]
    poses[120:, 0, 2] = poses[85, 0, 2]
    half_turn = np.diag([-1.0, -1.0, 1.0])
    true = [LoopHypothesis(60 + i, 59 - i, 0.99, "test", T_match_query=half_turn) for i in range(20)]
    flipped = [identity_loop(120 + k, 34) for k in range(15)]
    off = ds_filter(true + flipped, DsFilterConfig(heading_drift=0.0), poses).passed
    on = ds_filter(true + flipped, DsFilterConfig(), poses).passed
    assert off[len(true) :].sum() >= 10 and not on[len(true) :].any()
    assert on[: len(true)].sum() >= 15
    np.testing.assert_array_equal(on[: len(true)], off[: len(true)])
