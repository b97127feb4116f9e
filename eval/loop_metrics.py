"""Loop-detection quality over the score: precision / recall curves, AUC, recall at 100 % precision.

The convention, one for every source (our methods' detections, a ``loops.csv``, an external
detector's output such as iBoW-LCD), all scored by ``evaluate_loops``:

- Ground truth is the project's lower-triangular ``(N, N)`` boolean matrix (``truth[q, m]``:
  frame q revisits frame m); ``frontend.datasets.loop_truth`` reads published matrices and
  derives one from poses. With ``min_gap`` (e.g. 40: "matches more than 40 frames back")
  candidates and ground-truth entries with ``q - m <= min_gap`` are both ignored.
- Every query frame with a ground-truth loop counts in the recall's denominator, whether the
  method answered it or not.
- Scores are finite and ``>= 0``; higher means more confident, and 0 means "no loop". A query
  the method gave no answer for (no candidate, or an external output that never verified its
  candidate) has score 0, never NaN and never dropped: without a candidate it claims nothing at
  any threshold (a false negative when it has a loop); an unverified candidate keeps its match
  and claims only at the threshold 0, the end of the curve where everything proposed is taken.
- One decision per query frame, as usual for appearance-based loop closure: each query keeps its
  best-scoring candidate match; at a threshold ``thr`` the query *claims* a loop when it has a
  candidate scoring ``>= thr``. A claim is a true positive when the ground truth has a loop
  between the query and a frame within ``tolerance`` frames of the claimed match, and a false
  positive otherwise (also when the query does revisit some place but the claimed match is
  wrong).

Inputs are ``LoopDetection`` objects (their scored candidates), a CSV of ``query, match,
score`` rows (``loops.csv`` of a run qualifies), or the per-frame output file of iBoW-LCD
(Garcia-Fidalgo & Ortiz 2018), parsed and turned into candidates by ``eval.ibow_lcd``.
"""

from __future__ import annotations

import csv
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from loopgraph.eval.metrics import check_frame_pairs
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.types import LoopDetection

__all__ = [
    "loop_precision_recall",
    "loop_pose_errors",
    "wrong_pose",
    "wrong_pose_count",
    "OUTCOMES",
    "LoopEvaluation",
    "near_truth",
    "best_per_query",
    "truth_beyond_gap",
    "detection_scores",
    "read_scores_csv",
    "evaluate_loops",
    "evaluate_detections",
    "pr_from_labels",
]

OUTCOMES = ("TP", "FP", "FN", "TN")


def near_truth(truth: np.ndarray, tolerance: int = 0) -> np.ndarray:
    """The ground truth widened by ``tolerance`` frames along the match axis, shape (N, N), bool.

    ``near[q, m]`` holds when ``truth[q, m']`` does for some ``|m' - m| <= tolerance``.
    """
    truth = np.asarray(truth)
    if truth.ndim != 2 or truth.shape[0] != truth.shape[1] or truth.dtype != bool:
        raise ValueError(f"truth must be a square boolean (N, N) matrix, got {truth.shape} {truth.dtype}")
    if isinstance(tolerance, bool) or int(tolerance) != tolerance or tolerance < 0:
        raise ValueError(f"tolerance must be a non-negative integer, got {tolerance!r}")
    n, tol = truth.shape[0], int(tolerance)
    # One cumulative-sum pass: count of true entries in the window [m - tol, m + tol].
    padded = np.concatenate([np.zeros((n, 1), np.int64), np.cumsum(truth, axis=1)], axis=1)
    hi = np.minimum(np.arange(n) + tol + 1, n)
    lo = np.maximum(np.arange(n) - tol, 0)
    return (padded[:, hi] - padded[:, lo]) > 0


def best_per_query(
    queries: np.ndarray, matches: np.ndarray, scores: np.ndarray, n: int, min_gap: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The best-scoring match of every frame.

    Parameters
    ----------
    queries, matches : ndarray, shape (K,), int
        Candidate pairs, indices in ``[0, n)``; a query may appear several times.
    scores : ndarray, shape (K,)
        Finite and ``>= 0``, higher means more confident; 0 means "no loop".
    n : int
        Number of frames.
    min_gap : int or None
        Ignore candidates with ``query - match <= min_gap`` [frames]; None keeps every candidate.

    Returns
    -------
    match : ndarray, shape (n,), int
        Best match per frame, -1 where the frame has no (kept) candidate.
    score : ndarray, shape (n,), float64
        Its score, 0 where there is none. Ties keep the first candidate given.
    """
    q = np.asarray(queries, dtype=np.int64).reshape(-1)
    m = np.asarray(matches, dtype=np.int64).reshape(-1)
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    if not (q.shape == m.shape == s.shape):
        raise ValueError(
            f"queries, matches and scores must have one length, got {q.shape} {m.shape} {s.shape}"
        )
    if len(q) and (min(q.min(), m.min()) < 0 or max(q.max(), m.max()) >= n):
        raise ValueError(f"a query or match index lies outside [0, {n})")
    if not np.all(np.isfinite(s)):
        raise ValueError("scores contain NaN or inf")
    if np.any(s < 0):
        raise ValueError("scores must be >= 0 (0 means no loop)")
    if min_gap is not None:
        keep = q - m > _check_gap(min_gap)
        q, m, s = q[keep], m[keep], s[keep]
    best_match = np.full(n, -1, dtype=np.int64)
    best_score = np.zeros(n)
    # Stable sort by descending score: the first row of each query is its best candidate.
    order = np.argsort(-s, kind="stable")
    first = np.unique(q[order], return_index=True)[1]
    rows = order[first]
    best_match[q[rows]] = m[rows]
    best_score[q[rows]] = s[rows]
    return best_match, best_score


def _check_gap(min_gap: int) -> int:
    if isinstance(min_gap, bool) or int(min_gap) != min_gap or min_gap < 0:
        raise ValueError(f"min_gap must be a non-negative integer or None, got {min_gap!r}")
    return int(min_gap)


def truth_beyond_gap(truth: np.ndarray, min_gap: int | None = None) -> np.ndarray:
    """The ground truth without the loops ``q - m <= min_gap``, shape (N, N), bool (a copy).

    None returns the matrix unchanged (still a copy).
    """
    truth = np.array(truth, copy=True)
    if min_gap is not None:
        n = truth.shape[0]
        gap = np.arange(n)[:, None] - np.arange(n)[None, :]
        truth[gap <= _check_gap(min_gap)] = False
    return truth


def detection_scores(detections: Iterable[LoopDetection]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(queries, matches, scores)`` of every scored candidate of the detections, shape (K,) each."""
    rows = [(h.query, h.match, h.score) for d in detections for h in d.candidates]
    arr = np.array(rows, dtype=np.float64).reshape(-1, 3)
    return arr[:, 0].astype(np.int64), arr[:, 1].astype(np.int64), arr[:, 2]


def read_scores_csv(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(queries, matches, scores)`` from a CSV with a header naming ``query``, ``match``, ``score``.

    Other columns (a run's ``loops.csv`` has accepted, weight ...) are ignored.

    Raises
    ------
    DataError
        Naming file and line: missing file or column, a bad number.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DataError(path, "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(path, f"cannot read: {exc}") from None
    reader = csv.DictReader(text.splitlines())
    missing = {"query", "match", "score"} - set(reader.fieldnames or ())
    if missing:
        raise DataError(path, f"missing column(s) {sorted(missing)} in the header", 1)
    q, m, s = [], [], []
    for row in reader:
        try:
            q.append(int(row["query"]))
            m.append(int(row["match"]))
            s.append(float(row["score"]))
        except (TypeError, ValueError) as exc:
            raise DataError(path, f"bad row: {exc}", reader.line_num) from None
    return np.array(q, np.int64), np.array(m, np.int64), np.array(s, np.float64)


@dataclass(frozen=True)
class LoopEvaluation:
    """Precision / recall of a loop detector over its score, and every query's outcome.

    Attributes
    ----------
    match : ndarray, shape (N,), int
        Best claimed match per frame (-1: no candidate).
    score : ndarray, shape (N,)
        Its score (0: no candidate).
    correct : ndarray, shape (N,), bool
        The best match is a true loop within the tolerance.
    has_loop : ndarray, shape (N,), bool
        The frame revisits some place in the ground truth (beyond ``min_gap``).
    thresholds : ndarray, shape (T,)
        Distinct best scores of the queries that have a candidate, descending; the curve has
        one point per threshold.
    precision, recall : ndarray, shape (T,)
        At each threshold (precision 1 when nothing is claimed).
    true_positives, false_positives : ndarray, shape (T,), int
    auc : float
        Trapezoidal area under the (recall, precision) curve with the point (0, 1) prepended.
    average_precision : float
        ``sum_k (R_k - R_{k-1}) P_k`` with ``R_0 = 0``.
    recall_at_full_precision : float
        Largest recall among thresholds without a false positive (0 when there is none).
    threshold_at_full_precision : float
        The lowest threshold reaching it (NaN when there is none).
    tolerance : int
        The ±frames tolerance on the match.
    min_gap : int or None
        Candidates and true loops with ``query - match <= min_gap`` were ignored.
    """

    match: np.ndarray
    score: np.ndarray
    correct: np.ndarray
    has_loop: np.ndarray
    thresholds: np.ndarray
    precision: np.ndarray
    recall: np.ndarray
    true_positives: np.ndarray
    false_positives: np.ndarray
    auc: float
    average_precision: float
    recall_at_full_precision: float
    threshold_at_full_precision: float
    tolerance: int
    min_gap: int | None = None

    @property
    def queries_with_loops(self) -> int:
        """Number of frames with a loop in the ground truth."""
        return int(self.has_loop.sum())

    def outcomes(self, threshold: float) -> np.ndarray:
        """Outcome of every frame at ``threshold``, shape (N,), strings from ``OUTCOMES``.

        ``TP`` claimed and right; ``FP`` claimed and wrong (also a wrong match at a true revisit);
        ``FN`` a true revisit not claimed; ``TN`` no revisit and nothing claimed. A frame without
        a candidate claims nothing at any threshold.
        """
        claimed = (self.match >= 0) & (self.score >= threshold)
        out = np.where(self.has_loop, "FN", "TN").astype("<U2")
        out[claimed] = np.where(self.correct[claimed], "TP", "FP")
        return out

    def summary(self) -> dict:
        """The scalar figures as a plain dict (for JSON and reports)."""
        return {
            "queries_with_loops": self.queries_with_loops,
            "queries_with_candidates": int(np.count_nonzero(self.match >= 0)),
            "tolerance_frames": self.tolerance,
            "min_gap_frames": self.min_gap,
            "auc": self.auc,
            "average_precision": self.average_precision,
            "recall_at_100_precision": self.recall_at_full_precision,
            "threshold_at_100_precision": self.threshold_at_full_precision,
        }


def _curve(score: np.ndarray, correct: np.ndarray):
    """Thresholds (T,), TP (T,), FP (T,) of scored claims; ``score`` and ``correct`` shape (K,)."""
    order = np.argsort(-score, kind="stable")
    s, c = score[order], correct[order]
    tp, fp = np.cumsum(c), np.cumsum(~c)
    # The curve point of a threshold counts every claim scoring at least as much: the last of a tie.
    last = np.r_[np.nonzero(np.diff(s))[0], len(s) - 1] if len(s) else np.zeros(0, np.int64)
    return s[last], tp[last].astype(np.int64), fp[last].astype(np.int64)


def evaluate_loops(
    queries: np.ndarray,
    matches: np.ndarray,
    scores: np.ndarray,
    truth: np.ndarray,
    tolerance: int = 0,
    min_gap: int | None = None,
) -> LoopEvaluation:
    """Precision / recall over the score of candidate pairs against a ground-truth matrix.

    Parameters
    ----------
    queries, matches, scores : ndarray, shape (K,)
        Candidate pairs and their scores (see ``best_per_query``); queries absent here are
        queries without an answer (score 0, no claim).
    truth : ndarray, shape (N, N), bool
        Ground-truth loop matrix.
    tolerance : int
        A claimed match within this many frames of a true one counts as right.
    min_gap : int or None
        Ignore candidates and true loops with ``query - match <= min_gap`` [frames].

    Returns
    -------
    LoopEvaluation
    """
    truth = truth_beyond_gap(truth, min_gap)
    near = near_truth(truth, tolerance)
    n = near.shape[0]
    match, score = best_per_query(queries, matches, scores, n, min_gap)
    answered = match >= 0
    correct = np.zeros(n, dtype=bool)
    correct[answered] = near[np.nonzero(answered)[0], match[answered]]
    has_loop = truth.any(axis=1)
    n_loops = int(has_loop.sum())
    thresholds, tp, fp = _curve(score[answered], correct[answered])
    claims = tp + fp
    precision = np.where(claims > 0, tp / np.maximum(claims, 1), 1.0)
    recall = tp / n_loops if n_loops else np.ones(len(tp))
    r_prev = np.r_[0.0, recall[:-1]]
    p_prev = np.r_[1.0, precision[:-1]]
    clean = fp == 0
    if np.any(clean):
        best = np.max(recall[clean])
        at = np.nonzero(clean & (recall == best))[0][-1]
        r100, t100 = float(best), float(thresholds[at])
    else:
        r100, t100 = 0.0, float("nan")
    return LoopEvaluation(
        match=match,
        score=score,
        correct=correct,
        has_loop=has_loop,
        thresholds=thresholds,
        precision=precision,
        recall=recall,
        true_positives=tp,
        false_positives=fp,
        auc=float(np.sum((recall - r_prev) * (precision + p_prev) / 2.0)),
        average_precision=float(np.sum((recall - r_prev) * precision)),
        recall_at_full_precision=r100,
        threshold_at_full_precision=t100,
        tolerance=int(tolerance),
        min_gap=None if min_gap is None else int(min_gap),
    )


def evaluate_detections(
    detections: Iterable[LoopDetection], truth: np.ndarray, tolerance: int = 0, min_gap: int | None = None
) -> LoopEvaluation:
    """``evaluate_loops`` on the scored candidates of a method's ``LoopDetection`` objects.

    A detection without candidates is a query without an answer (score 0).
    """
    return evaluate_loops(*detection_scores(detections), truth, tolerance, min_gap)


def pr_from_labels(scores: np.ndarray, correct: np.ndarray) -> dict:
    """Precision / recall over the score of labelled candidates (e.g. a run's ``loops.csv``).

    Without a ground-truth matrix the recall counts only the correct candidates that were
    proposed: ``recall = TP(thr) / number of correct candidates``.

    Parameters
    ----------
    scores : ndarray, shape (K,)
    correct : ndarray, shape (K,), bool

    Returns
    -------
    dict
        ``thresholds``, ``precision``, ``recall`` (ndarrays (T,)), ``auc``, ``average_precision``,
        ``recall_at_100_precision`` (floats).
    """
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    c = np.asarray(correct, dtype=bool).reshape(-1)
    if s.shape != c.shape:
        raise ValueError(f"scores and labels must have one length, got {s.shape} and {c.shape}")
    n_true = int(c.sum())
    thresholds, tp, fp = _curve(s, c)
    precision = np.where(tp + fp > 0, tp / np.maximum(tp + fp, 1), 1.0)
    recall = tp / n_true if n_true else np.ones(len(tp))
    r_prev, p_prev = np.r_[0.0, recall[:-1]], np.r_[1.0, precision[:-1]]
    clean = fp == 0
    return {
        "thresholds": thresholds,
        "precision": precision,
        "recall": recall,
        "auc": float(np.sum((recall - r_prev) * (precision + p_prev) / 2.0)),
        "average_precision": float(np.sum((recall - r_prev) * precision)),
        "recall_at_100_precision": float(recall[clean].max()) if np.any(clean) else 0.0,
    }


def loop_pose_errors(pairs: np.ndarray, T_match_query: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Metric error of each loop's relative pose against the reference, shape (K, 2).

    Parameters
    ----------
    pairs : ndarray, shape (K, 2), int
        ``(query, match)`` frame indices.
    T_match_query : ndarray, shape (K, 3, 3)
        Each loop's measured pose of the query in the match's frame (SE(2)).
    reference : ndarray, shape (N, 3, 3)
        Reference poses ``T_world_frame``.

    Returns
    -------
    ndarray, shape (K, 2)
        Translation error [m] and absolute heading error [rad] of
        ``T_ref_match_query^-1 T_match_query``.
    """
    from loopgraph.frontend.geometry import relative, se2_params

    pairs = check_frame_pairs(pairs, len(reference))
    if len(pairs) == 0:
        return np.zeros((0, 2))
    ref = np.asarray(reference, dtype=np.float64)
    T_ref = relative(ref[pairs[:, 1]], ref[pairs[:, 0]])
    err = se2_params(relative(T_ref, np.asarray(T_match_query, dtype=np.float64).reshape(-1, 3, 3)))
    return np.stack([np.hypot(err[:, 0], err[:, 1]), np.abs(err[:, 2])], axis=1)


def wrong_pose(errors: np.ndarray, max_translation: float = 0.5, max_rotation: float = 0.1) -> np.ndarray:
    """Loops whose pose error (``loop_pose_errors``) exceeds ``max_translation`` [m] or
    ``max_rotation`` [rad], shape (K,), bool: a wrong constraint, whatever the distance between
    the two places (a correct constraint between scans 3.02 m apart is not a false loop)."""
    errors = np.asarray(errors, dtype=np.float64).reshape(-1, 2)
    return (errors[:, 0] > max_translation) | (errors[:, 1] > max_rotation)


def wrong_pose_count(hypotheses, reference) -> int | None:
    """How many loop hypotheses have a wrong relative pose (``wrong_pose``) against the reference.

    Parameters
    ----------
    hypotheses : iterable of LoopHypothesis
        Those without an SE(2) ``T_match_query`` are not counted.
    reference : sequence of ndarray (3, 3), one per frame
        Reference poses ``T_world_frame``.

    Returns
    -------
    int or None
        None when the reference is not planar at every frame (none, or SE(3)).
    """
    if any(r is None or np.shape(r) != (3, 3) for r in reference):
        return None
    posed = [h for h in hypotheses if h.T_match_query is not None and np.shape(h.T_match_query) == (3, 3)]
    if not posed:
        return 0
    pairs = np.array([(h.query, h.match) for h in posed], dtype=np.int64)
    errors = loop_pose_errors(pairs, np.array([h.T_match_query for h in posed]), np.asarray(reference))
    return int(wrong_pose(errors).sum())


def loop_precision_recall(accepted_pairs: np.ndarray, truth: np.ndarray, tolerance: int = 0) -> dict:
    """Precision and recall of accepted loop closures against a ground-truth loop matrix.

    A pair ``(q, m)`` is true when ``truth[q, m']`` holds for some ``|m' - m| <= tolerance``.
    Precision is the fraction of accepted pairs that are true (duplicates count each time);
    with no accepted pair it is undefined: None (``null`` in JSON), not a vacuous 1.0. Recall is
    the fraction of query rows having at least one loop in ``truth`` for which at least one true
    pair was accepted (0 when nothing was accepted); with no such row it is None too. The
    counts are returned as well.

    Parameters
    ----------
    accepted_pairs : ndarray, shape (K, 2), int
        ``(query, match)`` frame indices of the accepted loops.
    truth : ndarray, shape (N, N), bool
        ``truth[q, m]`` is True when frame q revisits the place of frame m.
    tolerance : int
        How many frames the match may be off, >= 0.

    Returns
    -------
    dict
        ``precision``, ``recall`` (float), ``true_positives``, ``false_positives``,
        ``queries_with_loops``, ``queries_detected`` (int).
    """
    near = near_truth(truth, tolerance)  # checks the matrix and the tolerance
    n = near.shape[0]
    truth = np.asarray(truth)
    pairs = check_frame_pairs(accepted_pairs, n)
    correct = near[pairs[:, 0], pairs[:, 1]]
    tp = int(correct.sum())
    fp = len(pairs) - tp
    has_loop = truth.any(axis=1)
    detected = np.zeros(n, dtype=bool)
    detected[pairs[correct, 0]] = True
    n_loops = int(has_loop.sum())
    n_detected = int((detected & has_loop).sum())
    return {
        "precision": tp / len(pairs) if len(pairs) else None,
        "recall": n_detected / n_loops if n_loops else None,
        "true_positives": tp,
        "false_positives": fp,
        "queries_with_loops": n_loops,
        "queries_detected": n_detected,
    }
