"""The front end alone on a sequence, scored against loop ground truth (``loopgraph detect``).

No odometry is needed: each frame goes to the loop-closure method (``backend.pipeline.run_frontend``),
every scored candidate is kept, and the candidates are scored with the one convention of
``eval.loop_metrics`` (recall at 100 % precision, PR-AUC, average precision). The method's own
accept decisions (``finish``) are scored apart as a precision / recall pair.

Ground truth, first found: the ``truth`` file of the ``[detect]`` table (any loop matrix or
``query,match`` pair list the readers know), the dataset's own (Lip6's ``.mat``, a ``simulate``
folder's loops, the synthetic world's, a CARMEN log's from its reference poses), or loops derived
from the frames' ground-truth poses within ``truth_radius``. Without any, only timing is reported.

Outputs of a run folder: ``detections.csv`` (query, match, score, rank, accepted: every scored
candidate), ``metrics.json``, ``pr.png`` (the curve with its R@100P point) and ``config.toml``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from loopgraph.backend.pipeline import FrontendResult
from loopgraph.eval.config_io import json_text
from loopgraph.frontend.atomic import atomic_write, atomic_write_text
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.types import Sequence

__all__ = ["DetectConfig", "DETECTION_FILES", "loop_truth_for", "detect_metrics", "write_detections"]

DETECTION_FILES = {"detections": "detections.csv", "metrics": "metrics.json", "pr": "pr.png"}


@dataclass(frozen=True)
class DetectConfig:
    """How ``detect`` scores (the ``[detect]`` table of a run configuration).

    Attributes
    ----------
    truth : str
        Ground-truth file (``.mat`` loop matrix, or a ``query,match`` pair list); empty: the
        dataset's own.
    tolerance : int
        A claimed match within this many frames of a true one counts as right (>= 0).
    min_gap : int
        Candidates and true loops with ``query - match <= min_gap`` frames are ignored (>= 0).
    truth_radius : float
        Radius [m] of the loops derived from ground-truth poses when nothing else gives a truth.
    """

    truth: str = ""
    tolerance: int = 0
    min_gap: int = 0
    truth_radius: float = 3.0

    def __post_init__(self) -> None:
        for name in ("tolerance", "min_gap"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ValueError(f"{name} must be an integer >= 0, got {value!r}")
        if not self.truth_radius > 0:
            raise ValueError(f"truth_radius must be > 0 [m], got {self.truth_radius}")
        if self.truth:
            object.__setattr__(self, "truth", str(Path(self.truth).expanduser().resolve()))


def loop_truth_for(sequence: Sequence, config: DetectConfig) -> tuple[np.ndarray | None, str]:
    """The ground-truth loop matrix to score against, shape (N, N) bool, and where it came from."""
    n = len(sequence)
    if config.truth:
        from loopgraph.frontend.datasets.loop_truth import read_loop_matrix, read_loop_pairs

        path = Path(config.truth)
        if not path.is_file():
            raise DataError(path, "ground-truth file not found")
        matrix = read_loop_matrix(path) if path.suffix.lower() == ".mat" else read_loop_pairs(path, n)
        if matrix.shape != (n, n):
            raise DataError(
                path, f"ground truth is {matrix.shape[0]} x {matrix.shape[1]}, the sequence has {n} frames"
            )
        return matrix, str(path)
    if sequence.loop_truth is not None:
        return np.asarray(sequence.loop_truth, dtype=bool), "dataset"
    if "ground_truth" in sequence.sensors:
        from loopgraph.frontend.datasets.loop_truth import loop_truth_from_poses

        poses = np.stack([frame.ground_truth for frame in sequence.frames])
        d = poses.shape[1] - 1
        matrix = loop_truth_from_poses(poses[:, :d, d], config.truth_radius, max(config.min_gap, 1))
        return matrix, f"poses within {config.truth_radius} m"
    return None, "none"


def _accepted_pairs(front: FrontendResult) -> np.ndarray:
    return np.asarray([(h.query, h.match) for h in front.hypotheses], dtype=np.int64).reshape(-1, 2)


def detect_metrics(
    front: FrontendResult, truth: np.ndarray | None, config: DetectConfig, truth_source: str
) -> tuple[dict[str, Any], Any]:
    """The figures of ``metrics.json`` and the ``LoopEvaluation`` (None without ground truth).

    Timing: ``ms_per_frame_mean`` / ``_p95`` / ``_max`` over every ``observe`` call, and
    ``ms_per_frame_last10`` (mean over the last 10 % of the frames, where a method whose cost
    grows with the map is slowest).
    """
    from loopgraph.eval.loop_metrics import evaluate_detections, loop_precision_recall, truth_beyond_gap

    ms = front.frame_seconds * 1000.0
    tail = ms[int(0.9 * len(ms)) :] if len(ms) else ms
    metrics: dict[str, Any] = {
        "frames": len(ms),
        "seconds": round(float(front.frame_seconds.sum() + front.finish_seconds), 4),
        "ms_per_frame_mean": float(np.mean(ms)) if len(ms) else 0.0,
        "ms_per_frame_p95": float(np.percentile(ms, 95)) if len(ms) else 0.0,
        "ms_per_frame_max": float(np.max(ms)) if len(ms) else 0.0,
        "ms_per_frame_last10": float(np.mean(tail)) if len(tail) else 0.0,
        "candidates": sum(len(d.candidates) for d in front.detections),
        "accepted": len(front.hypotheses),
        "truth": truth_source,
    }
    if truth is None:
        return metrics, None
    evaluation = evaluate_detections(front.detections, truth, config.tolerance, config.min_gap)
    summary = evaluation.summary()
    metrics.update(
        {
            "recall_at_100_precision": summary["recall_at_100_precision"],
            "threshold_at_100_precision": summary["threshold_at_100_precision"],
            "pr_auc": summary["auc"],
            "average_precision": summary["average_precision"],
            "queries_with_loops": summary["queries_with_loops"],
            "tolerance_frames": config.tolerance,
            "min_gap_frames": config.min_gap,
        }
    )
    pairs = _accepted_pairs(front)
    pairs = pairs[pairs[:, 0] - pairs[:, 1] > config.min_gap]
    own = loop_precision_recall(pairs, truth_beyond_gap(truth, config.min_gap), config.tolerance)
    metrics["accept_precision"] = own["precision"]
    metrics["accept_recall"] = own["recall"]
    metrics["accept_true_positives"] = own["true_positives"]
    metrics["accept_false_positives"] = own["false_positives"]
    return metrics, evaluation


def write_detections(
    out: Path, front: FrontendResult, metrics: dict[str, Any], evaluation, title: str
) -> None:
    """Write ``detections.csv``, ``metrics.json`` and (with ground truth) ``pr.png`` into ``out``."""
    accepted = {(h.query, h.match) for h in front.hypotheses}
    with atomic_write(out / DETECTION_FILES["detections"]) as handle:
        handle.write("query,match,score,rank,accepted\n")
        for detection in front.detections:
            for rank, h in enumerate(detection.candidates, start=1):
                handle.write(
                    f"{h.query},{h.match},{h.score:.6f},{rank},{int((h.query, h.match) in accepted)}\n"
                )
    atomic_write_text(out / DETECTION_FILES["metrics"], json_text(metrics))
    if evaluation is not None:
        from loopgraph.eval.plots import plot_pr_curve

        r100 = evaluation.recall_at_full_precision
        plot_pr_curve(
            out / DETECTION_FILES["pr"],
            title,
            {f"AUC {evaluation.auc:.3f}": (evaluation.recall, evaluation.precision)},
            {f"R@100P {100 * r100:.1f} %": (r100, 1.0)},
        )
