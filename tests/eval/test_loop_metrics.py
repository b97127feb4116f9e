"""Precision / recall over the score, AUC, recall at 100 % precision, outcomes, iBoW-LCD parsing."""

from __future__ import annotations

import numpy as np
import pytest

from loopgraph.eval import ibow_lcd as ibow
from loopgraph.eval import loop_metrics as lm
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.types import LoopDetection, LoopHypothesis


def _truth(n: int, pairs) -> np.ndarray:
    t = np.zeros((n, n), dtype=bool)
    for q, m in pairs:
        t[q, m] = True
    return t


def test_hand_computed_curve():
    # Frames 5, 6, 7 revisit 1, 2, 3; frame 8 revisits nothing.
    truth = _truth(10, [(5, 1), (6, 2), (7, 3)])
    q = np.array([5, 6, 7, 8, 5])
    m = np.array([1, 0, 3, 2, 4])
    s = np.array([0.9, 0.8, 0.5, 0.7, 0.2])  # 5's second candidate is worse and ignored
    e = lm.evaluate_loops(q, m, s, truth)
    np.testing.assert_array_equal(e.thresholds, [0.9, 0.8, 0.7, 0.5])
    np.testing.assert_array_equal(e.true_positives, [1, 1, 1, 2])
    np.testing.assert_array_equal(e.false_positives, [0, 1, 2, 2])
    np.testing.assert_allclose(e.precision, [1, 0.5, 1 / 3, 0.5])
    np.testing.assert_allclose(e.recall, [1 / 3, 1 / 3, 1 / 3, 2 / 3])
    assert e.recall_at_full_precision == pytest.approx(1 / 3)
    assert e.threshold_at_full_precision == 0.9
    assert e.average_precision == pytest.approx(1 / 3 * 1 + 1 / 3 * 0.5)
    assert e.auc == pytest.approx(1 / 3 * 1 + 1 / 3 * (1 / 3 + 0.5) / 2)
    out = e.outcomes(0.6)
    assert out[5] == "TP" and out[6] == "FP" and out[7] == "FN" and out[8] == "FP" and out[0] == "TN"


def test_convention_on_eight_frames_by_hand():
    """Unanswered query, unverified (score 0) candidate and ``min_gap``, worked out by hand.

    Truth: 5->1, 6->2, 7->3 and 4->3 (gap 1). Candidates (query, match, score): (5,1,.9) right,
    (5,0,.3) worse and ignored, (6,5,.8) gap 1, (6,2,0) right but unverified, (3,0,.6) wrong,
    (4,3,.95) gap 1; frame 7 has no answer.

    min_gap=2: 4->3 and the gap-1 candidates drop out. Queries with a loop: 5, 6, 7 (3).
    Best per query: 3 (0, .6) FP, 5 (1, .9) TP, 6 (2, 0) TP, 7 none (score 0, FN everywhere).
    thresholds .9, .6, 0 -> TP 1, 1, 2; FP 0, 1, 1; P 1, 1/2, 2/3; R 1/3, 1/3, 2/3.
    AUC = 1/3 (1 + 1)/2 + 0 + 1/3 (1/2 + 2/3)/2 = 19/36; AP = 1/3 + 1/3 * 2/3 = 5/9; R@100P 1/3.

    min_gap=None: 4->3 counts (4 queries); 6's best is (5, .8), wrong.
    thresholds .95, .9, .8, .6 -> TP 1, 2, 2, 2; FP 0, 0, 1, 2; P 1, 1, 2/3, 1/2;
    R 1/4, 1/2, 1/2, 1/2. AUC = 1/4 + 1/4 = 1/2 = AP; R@100P 1/2 at .9.
    """
    truth = _truth(8, [(5, 1), (6, 2), (7, 3), (4, 3)])
    q = np.array([5, 5, 6, 6, 3, 4])
    m = np.array([1, 0, 5, 2, 0, 3])
    s = np.array([0.9, 0.3, 0.8, 0.0, 0.6, 0.95])
    e = lm.evaluate_loops(q, m, s, truth, tolerance=0, min_gap=2)
    assert e.queries_with_loops == 3
    np.testing.assert_array_equal(e.match, [-1, -1, -1, 0, -1, 1, 2, -1])
    np.testing.assert_array_equal(e.score, [0, 0, 0, 0.6, 0, 0.9, 0, 0])
    np.testing.assert_array_equal(e.thresholds, [0.9, 0.6, 0.0])
    np.testing.assert_array_equal(e.true_positives, [1, 1, 2])
    np.testing.assert_array_equal(e.false_positives, [0, 1, 1])
    np.testing.assert_allclose(e.precision, [1, 1 / 2, 2 / 3])
    np.testing.assert_allclose(e.recall, [1 / 3, 1 / 3, 2 / 3])
    assert e.auc == pytest.approx(19 / 36)
    assert e.average_precision == pytest.approx(5 / 9)
    assert e.recall_at_full_precision == pytest.approx(1 / 3) and e.threshold_at_full_precision == 0.9
    assert list(e.outcomes(0.0)) == ["TN", "TN", "TN", "FP", "TN", "TP", "TP", "FN"]
    assert e.summary()["min_gap_frames"] == 2

    e = lm.evaluate_loops(q, m, s, truth, tolerance=0)
    assert e.queries_with_loops == 4
    np.testing.assert_array_equal(e.thresholds, [0.95, 0.9, 0.8, 0.6])
    np.testing.assert_array_equal(e.true_positives, [1, 2, 2, 2])
    np.testing.assert_array_equal(e.false_positives, [0, 0, 1, 2])
    np.testing.assert_allclose(e.precision, [1, 1, 2 / 3, 1 / 2])
    np.testing.assert_allclose(e.recall, [1 / 4, 1 / 2, 1 / 2, 1 / 2])
    assert e.auc == pytest.approx(1 / 2) and e.average_precision == pytest.approx(1 / 2)
    assert e.recall_at_full_precision == pytest.approx(1 / 2) and e.threshold_at_full_precision == 0.9


def test_detections_without_candidates_score_zero_and_count_in_recall():
    truth = _truth(8, [(6, 1), (7, 2)])
    dets = [LoopDetection(6, candidates=(LoopHypothesis(6, 1, 0.7, "x"),)), LoopDetection(7)]
    e = lm.evaluate_detections(dets, truth)
    assert e.score[7] == 0.0 and e.match[7] == -1 and not np.isnan(e.score).any()
    np.testing.assert_allclose(e.recall, [0.5])
    assert e.outcomes(0.0)[7] == "FN"


def test_negative_scores_and_bad_gap_are_rejected():
    truth = _truth(4, [(3, 0)])
    with pytest.raises(ValueError, match=">= 0"):
        lm.evaluate_loops([3], [0], [-0.1], truth)
    with pytest.raises(ValueError, match="min_gap"):
        lm.evaluate_loops([3], [0], [0.5], truth, min_gap=-1)


def test_tolerance_widens_the_match():
    truth = _truth(10, [(8, 2)])
    assert lm.evaluate_loops([8], [4], [1.0], truth, tolerance=1).recall_at_full_precision == 0.0
    assert lm.evaluate_loops([8], [4], [1.0], truth, tolerance=2).recall_at_full_precision == 1.0


def test_ties_form_one_point():
    truth = _truth(6, [(4, 1), (5, 2)])
    e = lm.evaluate_loops([4, 5], [1, 0], [0.5, 0.5], truth)
    assert len(e.thresholds) == 1 and e.precision[0] == 0.5


def test_detections_and_csv_agree(tmp_path):
    truth = _truth(8, [(6, 1), (7, 2)])
    dets = [
        LoopDetection(6, candidates=(LoopHypothesis(6, 1, 0.9, "x"), LoopHypothesis(6, 3, 0.4, "x"))),
        LoopDetection(7, candidates=(LoopHypothesis(7, 5, 0.6, "x"),)),
    ]
    a = lm.evaluate_detections(dets, truth)
    csv = tmp_path / "scores.csv"
    csv.write_text("query,match,score,accepted\n6,1,0.9,1\n6,3,0.4,0\n7,5,0.6,0\n")
    b = lm.evaluate_loops(*lm.read_scores_csv(csv), truth)
    np.testing.assert_array_equal(a.precision, b.precision)
    assert a.summary() == b.summary()


def test_bad_csv_names_file_and_line(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("query,match,score\n1,0,0.5\n2,x,0.5\n")
    with pytest.raises(DataError, match=r"bad.csv:3"):
        lm.read_scores_csv(bad)
    with pytest.raises(DataError, match="missing column"):
        (tmp_path / "h.csv").write_text("q,m\n")
        lm.read_scores_csv(tmp_path / "h.csv")


def test_pr_from_labels():
    pr = lm.pr_from_labels([0.9, 0.8, 0.1], [True, False, True])
    np.testing.assert_allclose(pr["recall"], [0.5, 0.5, 1.0])
    assert pr["recall_at_100_precision"] == 0.5


def test_ibow_parser(tmp_path):
    f = tmp_path / "ibow.txt"
    f.write_text(
        "0\t0\t0\t0\t0\t0\t0.1\t\n" * 3 + "0\t2\t1\t1\t90\t100\t2.5\t\n" + "0\t2\t1\t1\t10\t100\t2.5\t\n"
    )
    out = ibow.read_ibow_lcd(f)
    assert len(out) == 5 and out.inliers[3] == 90 and out.overlaps_previous[3]
    np.testing.assert_array_equal(out.consecutive(), [0, 0, 0, 1, 2])
    q, m, s = ibow.ibow_lcd_scores(out)
    np.testing.assert_array_equal(q, [3, 4])
    np.testing.assert_array_equal(s, [90, 10])
    # frame 3's run of islands (1) does not pass the gate: kept, unverified, score 0
    q, m, s = ibow.ibow_lcd_scores(out, min_consecutive=1)
    np.testing.assert_array_equal(q, [3, 4])
    np.testing.assert_array_equal(m, [1, 1])
    np.testing.assert_array_equal(s, [0, 10])
    (tmp_path / "bad.txt").write_text("1 2 3\n")
    with pytest.raises(DataError, match=r"bad.txt:1"):
        ibow.read_ibow_lcd(tmp_path / "bad.txt")


def test_ibow_reference_row(shared_data):
    """The reference row of iBoW-LCD on Lip6 Outdoor is reproducible (scripts/ibow_reference.py)."""
    from loopgraph.frontend.datasets.loop_truth import read_loop_matrix

    truth = read_loop_matrix(shared_data / "lip6_outdoor" / "groundtruth_angeli2008.mat")
    out = ibow.read_ibow_lcd(shared_data / "lip6_outdoor" / "ibow_lcd_loops.txt")
    assert len(out) == truth.shape[0] == 1063
    e = lm.evaluate_loops(*ibow.ibow_lcd_scores(out), truth, tolerance=10, min_gap=40)
    assert e.queries_with_loops == 603
    assert e.recall_at_full_precision == pytest.approx(571 / 603)
    # 427 frames have an island but no inlier: score 0, so they claim only at the end of the curve
    # (589 of the 603 queries then have a right match; dropping them would leave 582 and AUC 0.965)
    assert np.count_nonzero(ibow.ibow_lcd_scores(out)[2] == 0) == 427
    assert e.thresholds[-1] == 0 and e.true_positives[-1] == 589
    assert e.auc == pytest.approx(0.97428, abs=5e-5)
    assert e.average_precision == pytest.approx(0.97184, abs=5e-5)
    assert lm.evaluate_loops(*ibow.ibow_lcd_scores(out), truth, 0).recall_at_full_precision == pytest.approx(
        5 / 603
    )


def test_wrong_pose_scores_the_constraint_not_the_distance_between_the_places():
    from loopgraph.eval.loop_metrics import loop_pose_errors, wrong_pose
    from loopgraph.frontend.geometry import relative, se2

    reference = se2(np.array([0.0, 1.0, 3.02, 10.0]), np.zeros(4), np.array([0.0, 0.0, 0.3, 0.0]))
    pairs = np.array([[2, 0], [3, 1], [3, 0], [2, 1]])
    exact = relative(reference[pairs[:, 1]], reference[pairs[:, 0]])
    measured = exact.copy()
    measured[1] = measured[1] @ se2(0.6, 0.0, 0.0)  # 0.6 m off
    measured[2] = measured[2] @ se2(0.0, 0.0, 0.11)  # 0.11 rad off
    measured[3] = measured[3] @ se2(0.3, -0.3, 0.05)  # 0.42 m, 0.05 rad: within both bounds
    errors = loop_pose_errors(pairs, measured, reference)
    np.testing.assert_allclose(errors[0], [0.0, 0.0], atol=1e-12)  # 3.02 m apart, exact pose
    np.testing.assert_allclose(errors[1], [0.6, 0.0], atol=1e-12)
    np.testing.assert_allclose(errors[2], [0.0, 0.11], atol=1e-12)
    np.testing.assert_allclose(errors[3], [np.hypot(0.3, 0.3), 0.05], atol=1e-12)
    assert wrong_pose(errors).tolist() == [False, True, True, False]
    assert loop_pose_errors(np.zeros((0, 2), dtype=int), np.zeros((0, 3, 3)), reference).shape == (0, 2)


def test_wrong_pose_count_of_hypotheses_against_the_reference():
    from loopgraph.eval.loop_metrics import wrong_pose_count
    from loopgraph.frontend.geometry import relative, se2
    from loopgraph.frontend.types import LoopHypothesis

    reference = [se2(float(k), 0.0, 0.0) for k in range(10)]

    def loop(q: int, m: int, error) -> LoopHypothesis:
        return LoopHypothesis(q, m, 0.9, "t", {}, relative(reference[m], reference[q]) @ error, np.eye(3))

    right, off, turned = loop(9, 1, se2(0, 0, 0)), loop(8, 2, se2(0.6, 0, 0)), loop(7, 3, se2(0, 0, 0.2))
    unposed = LoopHypothesis(6, 0, 0.9, "t", {})
    assert wrong_pose_count([right, off, turned, unposed], reference) == 2
    assert wrong_pose_count([right], reference) == 0 and wrong_pose_count([], reference) == 0
    assert wrong_pose_count([right], [None] * 10) is None  # no planar reference
