"""``RerunRecorder``: the pipeline observer that writes a run's ``.rrd`` file with the ``log_*``
functions; the file appears only when the run has finished. Events after the frames (solve,
topology, end) are logged at the last frame.
"""

from __future__ import annotations

import contextlib
import os
import uuid
import weakref
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from loopgraph.backend.pose_graph import OptimizationResult, PoseGraph
from loopgraph.eval.recording.blueprint import default_blueprint
from loopgraph.eval.recording.evidence import log_evidence
from loopgraph.eval.recording.images import encode_image, thumbnail
from loopgraph.eval.recording.log import (
    log_detections,
    log_images,
    log_odometry_steps,
    log_position_errors,
    log_similarity,
    log_threshold,
    log_topology,
    log_trajectory,
    log_world,
    set_time,
    xy_of,
)
from loopgraph.eval.recording.loops import check_result, log_loop_images, log_loop_scans, log_loops
from loopgraph.eval.recording_layout import (
    GROUND_TRUTH,
    GROUND_TRUTH_COLOUR,
    threshold_of,
)
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.scan_geometry import scan_points
from loopgraph.frontend.types import Frame, LoopDetection, Sequence

_FLUSH_FRAMES = 256  # frames buffered between two sends (see RerunRecorder._flush)


def _file_batching() -> rr.ChunkBatcherConfig:
    """Few, large chunks: nobody watches a file live, and rerun's default 200 ms flush turns a slow
    run's every log call into its own chunk (each ~1 kB of schema: a third of the demo's file)."""
    return rr.ChunkBatcherConfig(flush_tick=10.0, flush_num_bytes=8 * 1024 * 1024, flush_num_rows=4096)


def _discard(stream: rr.RecordingStream, tmp: Path) -> None:
    """Close ``stream`` and delete its unfinished file (also run when a recorder is dropped)."""
    stream.disconnect()
    with contextlib.suppress(FileNotFoundError):
        os.unlink(tmp)


class RerunRecorder:
    """Pipeline observer writing a rerun recording (``.rrd``) with the ``log_*`` functions.

    Data go to a hidden temporary file beside ``path``; ``on_finished`` flushes and closes the
    stream and renames the file to ``path``, so no half-written recording is ever left there.
    Used as a context manager, a run that raises discards the temporary file, and one that ends
    without ``on_finished`` is finished on exit.

    Kept per frame for the views made after the solve: the odometry and ground-truth poses, a
    JPEG thumbnail of the image (a few kB) and the scan's end points.

    Parameters
    ----------
    path : path-like
        Output ``.rrd`` file; its folder must exist.
    application_id : str
        Rerun application id (the viewer keys blueprints by it).
    image_every : int
        Log the frame image every this many frames (>= 1); the first frame is always logged.
    recording_id : str or None
        Rerun recording id; a random UUID when None.
    """

    def __init__(
        self,
        path: str | Path,
        application_id: str = "loopgraph",
        *,
        image_every: int = 1,
        recording_id: str | None = None,
    ) -> None:
        path = Path(path)
        if not path.parent.is_dir():
            raise DataError(path, f"output folder {path.parent} does not exist")
        if path.is_dir():
            raise DataError(path, "is a folder, not a recording file")
        if isinstance(image_every, bool) or int(image_every) != image_every or image_every < 1:
            raise ValueError(f"image_every must be a positive integer, got {image_every!r}")
        self.path = path
        self.application_id = application_id
        self.image_every = int(image_every)
        self.recording_id = recording_id or str(uuid.uuid4())
        self._tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.part")
        self._stream = rr.RecordingStream(
            application_id, recording_id=self.recording_id, batcher_config=_file_batching()
        )
        self._stream.save(self._tmp, default_blueprint=default_blueprint())
        # A recorder dropped (or left at exit) before on_finished leaves no temporary file.
        self._finalizer = weakref.finalize(self, _discard, self._stream, self._tmp)
        self._open = True
        self._frames = 0
        self._last_index: int | None = None
        self._stamps: dict[int, float] = {}
        self._odometry: dict[int, np.ndarray] = {}  # T_odom_body per frame
        self._odometry_xy: dict[int, np.ndarray] = {}
        self._ground_truth: dict[int, np.ndarray] = {}  # T_world_body (3, 3) or (4, 4) per frame
        self._images: dict[int, bytes] = {}
        self._scans: dict[int, np.ndarray] = {}
        self._first_odometry: np.ndarray | None = None
        self._threshold: float | None = None
        self._detected: tuple[int, int] | None = None  # first and last query frame
        self._accepted_total = 0
        self._similarity: dict[tuple[int, int], float] = {}
        self._diagnostic_kinds: dict[str, str] = {}  # the plot of each diagnostics key, fixed at first sight
        # Buffered until the next _flush: frame indices, (frame, JPEG) pairs, (detection, total).
        self._pending_steps: list[int] = []
        self._pending_images: list[tuple[int, bytes]] = []
        self._pending_detections: list[tuple[LoopDetection, int]] = []
        self._last_step: int | None = None  # last frame whose odometry segment was sent

    # -- context manager ---------------------------------------------------------------------

    def __enter__(self) -> RerunRecorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if not self._open:
            return
        if exc_type is None:
            self.on_finished({})
        else:
            self.abort()

    def abort(self) -> None:
        """Close the stream and delete the temporary file; ``path`` is left untouched."""
        self._open = False
        self._finalizer()  # runs once; later calls do nothing

    def _check_open(self) -> None:
        if not self._open:
            raise RuntimeError(f"recorder for {self.path} is already finished")

    def _at_last_frame(self) -> None:
        if self._last_index is not None:
            set_time(self._stream, self._last_index, self._stamps.get(self._last_index))

    # -- PipelineObserver --------------------------------------------------------------------

    def on_start(self, sequence: Sequence, config: dict[str, Any]) -> None:
        """Name the recording after the sequence and note the method's acceptance threshold."""
        self._check_open()
        self._stream.send_recording_name(sequence.name)
        log_world(self._stream)
        method = (config or {}).get("method")
        self._threshold = None if method is None else threshold_of(method)

    def on_frame(self, frame: Frame, T_odom_body: np.ndarray) -> None:
        """Buffer the new odometry segment, the robot position and (every few frames) the image;
        they are sent every ``_FLUSH_FRAMES`` frames and before the solve.

        Parameters
        ----------
        frame : Frame
            The frame; its ground truth, image and scan are kept for the views after the solve.
        T_odom_body : ndarray or None, shape (3, 3) or (4, 4)
            Odometry pose of the frame; without one only the image is logged.
        """
        self._check_open()
        index = frame.index
        self._stamps[index] = float(frame.stamp)
        if frame.ground_truth is not None:
            self._ground_truth[index] = np.asarray(frame.ground_truth, dtype=np.float64)
        if frame.scan is not None:
            self._scans[index] = scan_points(frame.scan).astype(np.float32)
        self._last_index = index
        if T_odom_body is not None:
            pose = np.asarray(T_odom_body, dtype=np.float64)
            if self._first_odometry is None:
                self._first_odometry = pose
            self._odometry[index] = pose
            self._odometry_xy[index] = xy_of(pose)
            self._pending_steps.append(index)
        if frame.image is not None:
            # A thumbnail is kept for the loop views (a few kB a frame); the full image is logged.
            self._images[index] = thumbnail(frame.image)
            if self._frames % self.image_every == 0:
                self._pending_images.append((index, encode_image(frame.image)))
        self._frames += 1
        if self._frames % _FLUSH_FRAMES == 0:
            self._flush()

    def on_detection(self, detection: LoopDetection) -> None:
        """Note the best candidate score, the running count of accepted loops and their segments
        (logged with the next batch of frames)."""
        self._check_open()
        self._accepted_total += len(detection.decided)
        self._pending_detections.append((detection, self._accepted_total))
        first = detection.query if self._detected is None else self._detected[0]
        self._detected = (first, detection.query)
        for h in detection.candidates:
            key = (h.query, h.match)
            self._similarity[key] = max(h.score, self._similarity.get(key, 0.0))

    def on_filtered(self, proposed: list, filtered: Any, config: Any) -> None:
        """Log the DS filter stage's masses of every proposed hypothesis (see ``log_evidence``).

        Parameters
        ----------
        proposed : list of LoopHypothesis
            The method's hypotheses, in the filter's order.
        filtered : DsFilterResult
            Its ``evidence`` and ``passed`` for each of them.
        config : DsFilterConfig
            Its ``threshold`` is drawn.
        """
        self._check_open()
        log_evidence(self._stream, proposed, filtered.evidence, filtered.passed, config.threshold)

    def _stamps_of(self, frames: list[int]) -> np.ndarray | None:
        """The frames' stamps (F,) [s], or None when one is unknown (the time timeline is then left out)."""
        if not all(k in self._stamps for k in frames):
            return None
        return np.array([self._stamps[k] for k in frames], dtype=np.float64)

    def _flush(self) -> None:
        """Send the buffered frames and detections, a few ``send_columns`` calls per entity.

        Logging every frame on its own costs rerun ~0.3 ms per call and ~9 calls a frame; buffering
        ``_FLUSH_FRAMES`` frames is what keeps the recording's share of a run small.
        """
        if self._pending_steps:
            frames = self._pending_steps
            before = self._odometry_xy.get(self._last_step) if self._last_step is not None else None
            xy = np.stack([self._odometry_xy[k] for k in frames])
            log_odometry_steps(self._stream, frames, xy, before, self._stamps_of(frames))
            self._last_step = frames[-1]
        if self._pending_images:
            frames = [k for k, _ in self._pending_images]
            log_images(
                self._stream, frames, [jpeg for _, jpeg in self._pending_images], self._stamps_of(frames)
            )
        if self._pending_detections:
            detections = [d for d, _ in self._pending_detections]
            totals = [total for _, total in self._pending_detections]
            stamps = self._stamps_of([d.query for d in detections])
            log_detections(
                self._stream, detections, totals, self._odometry_xy, stamps, self._diagnostic_kinds
            )
        self._pending_steps, self._pending_images, self._pending_detections = [], [], []

    def on_optimized(self, graph: PoseGraph, result: OptimizationResult) -> None:
        """Log the optimised trajectory, the kept / rejected loops, their images or scans and
        (with ground truth for every frame) the position errors before and after the solve.

        Parameters
        ----------
        graph : PoseGraph
            The solved graph, nodes in frame order.
        result : OptimizationResult
            Optimised poses; ``loop_accepted`` and ``loop_weights`` (L,) in ``graph.loops`` order.
        """
        self._check_open()
        check_result(graph, result)
        self._flush()
        self._at_last_frame()
        log_loops(self._stream, graph, result)
        log_loop_images(self._stream, graph, result, self._images, self._stamps)
        log_loop_scans(self._stream, graph, result, self._scans, self._stamps)
        frames = sorted(self._odometry)
        poses = np.asarray(result.poses)
        stamps = np.array([self._stamps[k] for k in frames])
        complete = len(frames) == len(poses) and all(k in self._ground_truth for k in frames)
        # A trajectory needs strictly increasing stamps; a run without them gets no error plot.
        if complete and frames and np.all(np.diff(stamps) > 0):
            log_position_errors(
                self._stream,
                np.array(frames),
                stamps,
                np.stack([self._ground_truth[k] for k in frames]),
                np.stack([self._odometry[k] for k in frames]),
                poses,
            )

    def on_topology(self, topology: Any) -> None:
        """Log the topological map (see ``log_topology``)."""
        self._check_open()
        self._flush()
        self._at_last_frame()
        log_topology(self._stream, topology)

    def _ground_truth_in_odometry(self) -> np.ndarray:
        """Ground-truth positions (N, 2) [m] moved so the first pose sits on the first odometry pose."""
        truth = np.stack(list(self._ground_truth.values()))
        if self._first_odometry is None or self._first_odometry.shape != truth.shape[1:]:
            return xy_of(truth)
        T_odom_world = self._first_odometry @ np.linalg.inv(truth[0])
        return xy_of(T_odom_world @ truth)

    def on_finished(self, outputs: dict[str, Any]) -> None:
        """Log the ground truth, threshold and similarity; flush, close and move the file to ``path``."""
        if not self._open:
            return
        self._flush()
        if self._ground_truth:
            # Static: the reference is shown at every time, not only after the run.
            log_trajectory(
                self._stream, self._ground_truth_in_odometry(), GROUND_TRUTH, GROUND_TRUTH_COLOUR, static=True
            )
        if self._threshold is not None and self._detected is not None:
            log_threshold(self._stream, self._threshold, *self._detected)
        if self._similarity:
            n = 1 + max(max(self._stamps, default=0), *(max(k) for k in self._similarity))
            self._at_last_frame()
            log_similarity(self._stream, self._similarity, n)
        self._finalizer.detach()
        self._open = False
        self._stream.flush()
        self._stream.disconnect()  # closes the file sink (writes the footer) before the rename
        try:
            os.replace(self._tmp, self.path)
        except OSError:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self._tmp)
            raise
