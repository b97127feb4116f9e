"""Calibration (isotonic knots, measured ignorance) and the fusion of sources by Dempster's rule."""

import dataclasses

import numpy as np
import pytest

from loopgraph.frontend.evidence.calibration import (
    VARIANTS,
    Calibration,
    Knots,
    calibration_for,
    fit_calibration,
    isotonic_knots,
    load_calibrations,
    roc_auc,
)
from loopgraph.frontend.evidence.dempster_shafer import binary_mass, combine_dempster
from loopgraph.frontend.evidence.ds_filter import DsFilterConfig
from loopgraph.frontend.evidence.fusion import (
    FUSION_KEYS,
    fuse_sources,
    group_hypotheses,
    group_loops,
    representative,
    source_hypotheses,
)
from loopgraph.frontend.evidence.neighbours import neighbour_weight
from loopgraph.frontend.geometry import se2
from loopgraph.frontend.types import LoopDetection, LoopHypothesis


def test_isotonic_knots_pool_violators_by_hand():
    # bins of one score each: labels 0, 1, 0, 1 -> Laplace rates 1/3, 2/3, 1/3, 2/3; PAV merges
    # the middle pair to (1 + 1) / (2 + 2)
    knots_s, knots_b = isotonic_knots(np.array([0.1, 0.2, 0.3, 0.4]), np.array([0, 1, 0, 1]), bins=4)
    np.testing.assert_allclose(knots_s, [0.1, 0.25, 0.4])
    np.testing.assert_allclose(knots_b, [1 / 3, 0.5, 2 / 3])


def test_isotonic_fit_is_monotone_and_tracks_the_frequency():
    rng = np.random.default_rng(3)
    scores = rng.uniform(0, 1, 4000)
    labels = rng.uniform(0, 1, 4000) < scores**2  # P(correct | s) = s^2
    knots = Knots(*isotonic_knots(scores, labels))
    grid = np.linspace(0.1, 0.9, 9)
    assert np.all(np.diff(knots(grid)) >= 0)
    np.testing.assert_allclose(knots(grid), grid**2, atol=0.08)
    assert knots(-1.0) == knots.beliefs[0] and knots(2.0) == knots.beliefs[-1]  # clamped


def test_roc_auc_and_ignorance():
    assert roc_auc([0.1, 0.2, 0.8, 0.9], [0, 0, 1, 1]) == 1.0
    assert roc_auc([0.5, 0.5], [0, 1]) == 0.5  # a tie counts half
    assert np.isnan(roc_auc([0.1, 0.2], [1, 1]))
    perfect = fit_calibration([0.1, 0.2, 0.8, 0.9], [False, False, True, True], [False, False, True, True])
    assert perfect.ignorance == 0.0 and perfect.belief([0.9], [True])[0] == pytest.approx(0.75)  # 2 of 2
    chance = fit_calibration([0.1, 0.2, 0.3, 0.4], [False] * 4, [True, False, True, False])  # flat fit
    assert chance.ignorance == pytest.approx(1.0)  # AUC 0.5 after calibration: knows nothing


def test_knots_reject_decreasing_beliefs():
    with pytest.raises(ValueError, match="non-decreasing"):
        Knots((0.0, 1.0), (0.8, 0.2))


def test_shipped_table_covers_every_fusable_method():
    tables = load_calibrations()
    for method in ("sphere-tsidf", "fs", "laser-bayes", "ds-cluster"):
        for variant in VARIANTS:
            cal = calibration_for(method, variant)
            assert 0.0 <= cal.ignorance <= 1.0 and cal.accepted.samples + cal.candidate.samples > 100
            assert (method, variant) in tables
        # the odometry variant keeps only what odometry leaves standing: never more samples
        everything, consistent = calibration_for(method, "images"), calibration_for(method, "odometry")
        assert consistent.accepted.samples <= everything.accepted.samples
    with pytest.raises(ValueError, match="no calibration for method 'nope'"):
        calibration_for("nope", "images")


def _flat(belief: float, ignorance: float) -> Calibration:
    """Every score maps to ``belief``."""
    return Calibration(Knots((0.0, 1.0), (belief, belief)), Knots((0.0, 1.0), (belief, belief)), ignorance)


def _hyp(q, m, score=0.5, method="a", info=1.0):
    return LoopHypothesis(q, m, score, method, {}, se2(0.0, 0.0, 0.0), np.eye(3) * info)


def test_source_hypotheses_prefer_the_accepted_one():
    best, taken, other = _hyp(100, 10, 0.9), _hyp(100, 50, 0.4), _hyp(102, 30, 0.3)
    detections = [
        LoopDetection(100, (best, taken), (taken,)),
        LoopDetection(101),
        LoopDetection(102, (other,)),
    ]
    hyps, accepted = source_hypotheses(detections)
    assert hyps == [taken, other] and accepted.tolist() == [True, False]


def test_source_hypotheses_count_a_loop_accepted_late_for_its_own_query():
    first, tracked, own = _hyp(100, 10, 0.2), _hyp(100, 12, 0.6), _hyp(103, 14, 0.7)
    detections = [
        LoopDetection(100, (first,)),
        LoopDetection(101),
        LoopDetection(103, (own,), (own,), late_accepted=(tracked,)),
    ]
    hyps, accepted = source_hypotheses(detections)
    assert hyps == [tracked, own] and accepted.tolist() == [True, True]


def test_a_late_loop_must_belong_to_an_earlier_query():
    with pytest.raises(ValueError, match="late loop for query 103"):
        LoopDetection(103, late_accepted=(_hyp(103, 14),))


def test_groups_join_neighbouring_pairs_of_different_sources_only():
    pairs = {"a": np.array([[100, 10], [101, 11]]), "b": np.array([[103, 12], [300, 200]])}
    supports = {"a": np.array([0.9, 0.8]), "b": np.array([0.5, 0.7])}
    groups = group_hypotheses(pairs, supports, tolerance=5)
    # a0 opens and takes b0 (d_H 5); a1 cannot join a group of its own source; b1 is alone
    assert groups == [(("a", 0), ("b", 0)), (("a", 1),), (("b", 1),)]
    # at 4 frames a0 stays alone and a1 takes b0 (d_H 3); at 2 nothing joins (order: support)
    assert group_hypotheses(pairs, supports, tolerance=4) == [(("a", 0),), (("a", 1), ("b", 0)), (("b", 1),)]
    assert group_hypotheses(pairs, supports, tolerance=2) == [
        (("a", 0),),
        (("a", 1),),
        (("b", 1),),
        (("b", 0),),
    ]


def test_a_group_takes_the_other_sources_answer_for_the_same_query_first():
    pairs = {"a": np.array([[100, 10]]), "b": np.array([[101, 10], [100, 14], [120, 40]])}
    supports = {"a": np.array([0.9]), "b": np.array([0.2, 0.5, 0.8])}
    # b's answer for query 100 (d_H 4) beats its nearer answer for query 101 (d_H 1)
    assert group_hypotheses(pairs, supports, tolerance=5) == [(("a", 0), ("b", 1)), (("b", 2),), (("b", 0),)]
    # beyond the tolerance the same query does not count: the nearest within it is taken
    assert group_hypotheses(pairs, supports, tolerance=3) == [(("a", 0), ("b", 0)), (("b", 2),), (("b", 1),)]


def test_two_agreeing_sources_by_hand():
    config = DsFilterConfig(odometry_drift=0.0, cycle_tolerance=None)
    hyps = {"a": [_hyp(100, 10)], "b": [_hyp(100, 12, method="b", info=4.0)]}
    accepted = {"a": np.array([True]), "b": np.array([True])}
    cals = {"a": _flat(0.8, 0.25), "b": _flat(0.7, 0.5)}
    (fused,) = fuse_sources(hyps, accepted, cals, config, tolerance=5, name="fusion")
    expected, k = combine_dempster(binary_mass(0.8, 0.75), binary_mass(0.7, 0.5))
    assert fused.hypothesis.score == pytest.approx(expected[{"H"}])
    assert fused.conflict == pytest.approx(k) and k > 0
    ev = fused.hypothesis.evidence
    assert set(FUSION_KEYS) <= set(ev) and ev["fusion_sources"] == 2.0
    assert ev["belief_a"] == pytest.approx(0.8) and ev["belief_b"] == pytest.approx(0.7)
    # a opens the group (higher support), b's answer for the same frame has the more informative
    # pose: its pair and pose stand
    assert fused.members == (("a", 0), ("b", 0))
    assert fused.hypothesis.method == "fusion"
    assert (fused.hypothesis.query, fused.hypothesis.match) == (100, 12)
    np.testing.assert_allclose(fused.hypothesis.information, np.eye(3) * 4.0)


def test_a_decided_group_hands_over_the_sure_loop_of_each_of_its_query_frames():
    config = DsFilterConfig(odometry_drift=0.0, cycle_tolerance=None)
    # b tracked the revisit back to frame 98, a recognises it from 102 on with a better pose
    hyps = {"a": [_hyp(102, 11, info=4.0)], "b": [_hyp(98, 9, method="b")]}
    accepted = {"a": np.array([True]), "b": np.array([True])}
    for b_belief, handed in ((0.95, [(102, 11), (98, 9)]), (0.5, [(102, 11)])):
        cals = {"a": _flat(0.95, 0.05), "b": _flat(b_belief, 0.05)}
        (fused,) = fuse_sources(hyps, accepted, cals, config, tolerance=10, name="fusion")
        assert fused.hypothesis.score >= 0.9
        loops = group_loops(fused, hyps, threshold=0.9)
        assert [(h.query, h.match) for h in loops] == handed  # b's own support must reach 0.9
        assert all(h.score == fused.hypothesis.score and h.method == "fusion" for h in loops)
        assert all(h.evidence["fused_support"] == fused.hypothesis.score for h in loops)
    np.testing.assert_allclose(loops[0].information, np.eye(3) * 4.0)


def test_odometry_that_disagrees_leaves_doubt():
    config = DsFilterConfig(cycle_tolerance=None)
    n = 120
    straight = np.stack([se2(float(i), 0.0, 0.0) for i in range(n)])  # a straight line: no revisit
    hyps = {"a": [_hyp(110, 10)]}
    cals = {"a": _flat(0.95, 0.1)}
    (with_odo,) = fuse_sources(hyps, {"a": np.array([True])}, cals, config, 5, "appearance", straight)
    (images,) = fuse_sources(hyps, {"a": np.array([True])}, cals, config, 5, "appearance")
    assert images.hypothesis.score == pytest.approx(0.95 * 0.9)
    # 100 m apart by odometry after 100 m driven: m(notH) = 1 from odometry, Yager turns the
    # conflict with m(H) = 0.855 into ignorance
    ev = with_odo.hypothesis.evidence
    assert with_odo.hypothesis.score < 1e-6
    assert ev["fusion_odometry_conflict"] == pytest.approx(0.855) and ev["fused_theta"] == pytest.approx(
        0.855
    )


def test_sources_that_contradict_each_other_by_yager_leave_doubt():
    config = DsFilterConfig(odometry_drift=0.0, cycle_tolerance=None)
    hyps = {"a": [_hyp(100, 10)], "b": [_hyp(101, 10, method="b")]}
    accepted = {"a": np.array([True]), "b": np.array([True])}
    cals = {"a": _flat(0.95, 0.05), "b": _flat(0.05, 0.05)}  # a says H, b says notH, both sure
    (dempster,) = fuse_sources(hyps, accepted, cals, config, tolerance=5, name="fusion")
    (yager,) = fuse_sources(hyps, accepted, cals, config, tolerance=5, name="fusion", source_rule="yager")
    a, b = binary_mass(0.95, 0.95), binary_mass(0.05, 0.95)
    k = a[{"H"}] * b[{"notH"}] + a[{"notH"}] * b[{"H"}]
    assert dempster.conflict == pytest.approx(k) and yager.conflict == pytest.approx(k)
    # Dempster renormalises the conflict away: H and notH share it equally (about 0.49 each);
    # Yager keeps it as ignorance, so the support stays what the two agree on (about 0.09)
    h_agreed = a[{"H"}] * b[{"H"}] + a[{"H"}] * b.ignorance + a.ignorance * b[{"H"}]
    assert dempster.hypothesis.score == pytest.approx(h_agreed / (1 - k)) and dempster.hypothesis.score > 0.45
    assert yager.hypothesis.score == pytest.approx(h_agreed) and yager.hypothesis.score < 0.1
    assert yager.hypothesis.evidence["fused_theta"] == pytest.approx(k + a.ignorance * b.ignorance)


def test_a_candidate_the_source_did_not_accept_gets_neighbour_evidence_but_gives_none():
    config = DsFilterConfig(odometry_drift=0.0, cycle_tolerance=None, d_th=10.0)
    sure_or_not = Calibration(Knots((0.0, 1.0), (0.9, 0.9)), Knots((0.0, 1.0), (0.1, 0.1)), 0.2)
    hyps = {"a": [_hyp(100, 10), _hyp(101, 11), _hyp(102, 12)]}  # the end of a revisit
    accepted = {"a": np.array([True, False, False])}
    fused = {
        f.hypothesis.query: f for f in fuse_sources(hyps, accepted, {"a": sure_or_not}, config, 0, "fusion")
    }
    own = binary_mass(0.9, 0.8)
    # the two candidates' low beliefs do not count against the accepted loop: its own masses stand
    assert fused[100].hypothesis.score == pytest.approx(own[{"H"}])
    # each candidate is decided with the accepted neighbour's evidence (d_H 2 and 4 frames)
    for query, d_h in ((101, 2.0), (102, 4.0)):
        expected, _ = combine_dempster(
            binary_mass(0.1, 0.8), binary_mass(0.9, float(neighbour_weight(d_h, 10.0)))
        )
        assert fused[query].hypothesis.score == pytest.approx(expected[{"H"}])
        assert fused[query].hypothesis.score > binary_mass(0.1, 0.8)[{"H"}]


def test_the_representative_is_about_the_openers_query_unless_none_of_those_has_a_pose():
    loose, tight = np.diag([11.0, 11.0, 400.0]), np.diag([400.0, 400.0, 1e4])
    opener = LoopHypothesis(200, 20, 0.99, "a", {}, se2(0.1, 0.0, 0.0), loose)
    same_query = LoopHypothesis(200, 21, 0.90, "b", {}, se2(0.2, 0.0, 0.0), tight)
    neighbour = LoopHypothesis(201, 21, 0.95, "c", {}, se2(0.3, 0.0, 0.0), 10 * tight)
    hypotheses = {"a": [opener], "b": [same_query], "c": [neighbour]}
    # the most informative of the opener's frame, not the neighbouring frame's tighter one
    assert representative((("a", 0), ("b", 0), ("c", 0)), hypotheses) is same_query
    assert representative((("a", 0), ("c", 0)), hypotheses) is opener
    no_pose = dataclasses.replace(opener, T_match_query=None, information=None)
    assert representative((("a", 0), ("c", 0)), {"a": [no_pose], "c": [neighbour]}) is neighbour
