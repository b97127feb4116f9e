"""Member runs for the fusion benchmark and the calibration, cached so that both resume.

One cell = one loop-closure method on one dataset through ``loopgraph.detect``: its detections
(distributions dropped), the frames' odometry, ground truth and stamps, the time of every
``observe`` call, and the standard front-end metrics (``eval.detect``). Pickled under
``CACHE/members/METHOD__DATASET.pkl`` (written atomically: an interrupted run resumes).

``replay`` turns a cell back into a method whose ``observe`` returns the recorded detection and
whose ``finish`` the recorded decisions (a batch method's own, where the cell has them), so
that ``fusion`` and ``appearance`` are evaluated through their own code (``FusionMethod``) on the
recorded member outputs, and ``frames`` into light frames (no images, but their camera model) for
the pipeline; a replayed member keeps its method's ``cameras``, so that ``fusion`` does not run it
on frames it does not model (``fs`` and ``ds-cluster`` on Lip6), as in a live run.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path
from typing import ClassVar

import numpy as np

from loopgraph.frontend.datasets.data_root import data_root
from loopgraph.frontend.types import Frame, LoopDetection, LoopHypothesis

DATASETS = {
    # name: (source relative to the data root or "synthetic", dataset options, tolerance, min_gap)
    "lip6": ("lip6_outdoor", {"truth": "angeli"}, 10, 40),
    **{f"synthetic-{s}": ("synthetic", {"seed": s}, 0, 40) for s in (0, 1, 2, 10, 11, 12)},
    "synthetic-0-1k": ("synthetic", {"seed": 0, "frames": 1000}, 0, 40),
    "synthetic-0-10k": ("synthetic", {"seed": 0, "frames": 10000}, 0, 40),
}
TRAINING = ("synthetic-10", "synthetic-11", "synthetic-12")
CAMERAS = {"lip6": "pinhole"}  # the camera of a dataset's frames; the synthetic world's: panoramas
NEEDS = {"laser-bayes": "scan"}


def source_of(dataset: str, data: Path | None = None) -> str:
    source = DATASETS[dataset][0]
    return source if source == "synthetic" else str((data or data_root()) / source)


def available(method: str, dataset: str) -> bool:
    """Whether the method can run on the dataset (laser-bayes needs scans: none on Lip6)."""
    return not (method in NEEDS and DATASETS[dataset][0] != "synthetic")


def _pack(h: LoopHypothesis) -> tuple:
    return (h.query, h.match, h.score, h.method, dict(h.evidence), h.T_match_query, h.information)


def _unpack_detection(packed: tuple) -> LoopDetection:
    query, candidates, accepted, diagnostics, *late = packed  # cells before late loops have four fields
    return LoopDetection(
        query, tuple(LoopHypothesis(*c) for c in candidates), tuple(LoopHypothesis(*a) for a in accepted),
        diagnostics, late_accepted=tuple(LoopHypothesis(*a) for a in (late[0] if late else ())),
    )  # fmt: skip


def _load(path: Path) -> dict:
    with open(path, "rb") as handle:
        cell = pickle.load(handle)
    cell["detections"] = [_unpack_detection(d) for d in cell["detections"]]
    return cell


class _Frames:
    """Observer that records each frame's odometry, ground truth and stamp."""

    def __init__(self) -> None:
        self.odometry, self.truth, self.stamps = [], [], []

    def on_frame(self, frame: Frame, odometry) -> None:
        self.odometry.append(None if frame.odometry is None else np.array(frame.odometry))
        self.truth.append(None if frame.ground_truth is None else np.array(frame.ground_truth))
        self.stamps.append(frame.stamp)


def member_cell(method: str, dataset: str, cache: Path) -> dict:
    """The cell of ``method`` on ``dataset``, computed and pickled if absent."""
    from loopgraph.eval.api import detect

    path = cache / "members" / f"{method}__{dataset}.pkl"
    if path.is_file():
        return _load(path)
    _, options, tolerance, min_gap = DATASETS[dataset]
    frames = _Frames()
    result = detect(
        source_of(dataset), method=method, dataset_options=options, tolerance=tolerance, min_gap=min_gap,
        observers=[frames],
    )  # fmt: skip
    sequence = result.sequence
    twins = None
    if DATASETS[dataset][0] == "synthetic":
        from loopgraph.frontend.datasets.synthetic import self_similar_pairs

        twins = self_similar_pairs(sequence)
    cell = {
        "method": method,
        "dataset": dataset,
        "detections": [
            (
                d.query,
                [_pack(h) for h in d.candidates],
                [_pack(h) for h in d.accepted],
                dict(d.diagnostics),
                [_pack(h) for h in d.late_accepted],
            )
            for d in result.frontend.detections
        ],
        "finished": [_pack(h) for h in result.frontend.hypotheses],  # the method's own finish()
        "frame_seconds": np.asarray(result.frontend.frame_seconds),
        "finish_seconds": result.frontend.finish_seconds,
        "odometry": frames.odometry,
        "ground_truth": frames.truth,
        "stamps": frames.stamps,
        "truth": None if result.truth is None else np.asarray(result.truth),
        "twins": twins,
        "sensors": tuple(sequence.sensors),
        "provenance": dict(sequence.provenance),
        "name": sequence.name,
        "metrics": result.metrics,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    with open(tmp, "wb") as handle:
        pickle.dump(cell, handle)
    os.replace(tmp, path)
    return _load(path)


class Replay:
    """A method that answers each frame with a recorded detection (``observe``) and decision (``finish``)."""

    name: ClassVar[str] = "replay"

    def __init__(self, cell: dict) -> None:
        from loopgraph.frontend.methods import method_class

        self.config = None
        self._by_query = {d.query: d for d in cell["detections"]}
        self._accepted: list[LoopHypothesis] = []
        # a batch method's decisions (ds-cluster's clustering) are its finish(), not its online answers
        finished = cell.get("finished")  # cells made before it was recorded: the online answers
        self._finished = None if finished is None else [LoopHypothesis(*h) for h in finished]
        self.method = cell["method"]
        # the recorded method's camera models, so that fusion leaves it out where it did live
        self.cameras = getattr(method_class(self.method), "cameras", None)

    def observe(self, frame: Frame) -> LoopDetection:
        detection = self._by_query.get(frame.index, LoopDetection(frame.index))
        self._accepted.extend(detection.decided)
        return detection

    def finish(self) -> list[LoopHypothesis]:
        return list(self._accepted if self._finished is None else self._finished)

    def reset(self) -> None:
        self._accepted = []


def replay_frames(cell: dict) -> list[Frame]:
    """The cell's frames without images or scans (odometry, ground truth, stamps and camera model)."""
    camera = CAMERAS.get(cell["dataset"], "equirectangular")
    return [
        Frame(i, float(t), odometry=o, ground_truth=g, camera=camera)
        for i, (t, o, g) in enumerate(
            zip(cell["stamps"], cell["odometry"], cell["ground_truth"], strict=True)
        )
    ]


def replayed_fusion(name: str, cells: dict[str, dict], **options):
    """``fusion`` (or ``appearance`` with one sphere-tsidf cell) whose members replay ``cells``."""
    from loopgraph.frontend.methods import make_method

    method = make_method(name, {"methods": list(cells), **options} if name == "fusion" else options)
    method.members = {m: Replay(cell) for m, cell in cells.items()}
    method.reset()
    return method
