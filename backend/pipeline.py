"""The processing pipeline: frames → loop-closure method → pose graph → solve → topology.

Pure orchestration: every stage is a library call, every event goes to the observers
(``backend.observer``), and nothing is written here: the caller's ``finish`` (``loopgraph.process``
passes one that writes ``eval.outputs``) runs before the observers hear ``on_finished``.
Every frame is a keyframe in this version (no keyframe selection yet).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np

from loopgraph.backend.config import BackendConfig
from loopgraph.backend.heading_bias import HeadingBias, debiased_odometry
from loopgraph.backend.observer import PipelineObserver
from loopgraph.backend.odometry_covariance import odometry_noise
from loopgraph.backend.pose_graph import OptimizationResult, PoseGraph, build_pose_graph, loop_constraints
from loopgraph.backend.solve import solve
from loopgraph.backend.topology import TopologicalMap, build_topology, topology_from_appearance
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.evidence.ds_filter import DsFilterConfig, DsFilterResult, ds_filter
from loopgraph.frontend.methods.base import LoopClosureMethod
from loopgraph.frontend.types import Frame, LoopDetection, LoopHypothesis, Sequence

# BackendConfig: from backend.config, re-exported for the pipeline's callers
__all__ = [
    "BackendConfig",
    "BackendSolution",
    "FrontendResult",
    "PipelineResult",
    "build_and_solve",
    "run_frontend",
    "run_pipeline",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PipelineResult:
    """Everything a run produced.

    An *appearance-only* run (a sequence without odometry, a method that builds its own
    topological map: ``appearance-map``, ``gist``, ``hog``) has no metric part: ``odometry``,
    ``optimized``, ``graph`` and ``result`` are None and ``topology`` is the method's map.

    Attributes
    ----------
    stamps : ndarray, shape (N,)
        Frame times [s].
    odometry : ndarray, shape (N, 3, 3), or None
        Odometry poses ``T_odom_body``.
    optimized : ndarray, shape (N, 3, 3), or None
        Optimised poses ``T_world_body``.
    ground_truth : ndarray or None, shape (N, 3, 3)
        Reference poses when every frame has one.
    detections : list of LoopDetection
        The method's answer to each query frame.
    hypotheses : list of LoopHypothesis
        The loop hypotheses handed to the back end (before its decision): the method's final
        ones, or those the filter kept.
    graph : PoseGraph or None
    result : OptimizationResult or None
    topology : TopologicalMap
    timing : dict of str to float
        Wall time of the stages [s]: ``frontend`` (the filter included), ``backend``,
        ``topology``, ``total``.
    proposed : list of LoopHypothesis or None
        The method's final hypotheses before the filter; None when no filter ran.
    filtered : DsFilterResult or None
        The filter's masses before and after for every proposed hypothesis; None without one.
    heading_bias : HeadingBias or None
        The odometry heading bias the back end estimated and took out (``[backend]
        heading_bias``); None when it did not.
    """

    stamps: np.ndarray
    odometry: np.ndarray | None
    optimized: np.ndarray | None
    ground_truth: np.ndarray | None
    detections: list[LoopDetection]
    hypotheses: list[LoopHypothesis]
    graph: PoseGraph | None
    result: OptimizationResult | None
    topology: TopologicalMap
    timing: dict[str, float] = field(default_factory=dict)
    proposed: list[LoopHypothesis] | None = None
    filtered: DsFilterResult | None = None
    heading_bias: HeadingBias | None = None

    @property
    def appearance_only(self) -> bool:
        """True for a run without odometry (no metric part)."""
        return self.result is None

    def accepted_loops(self) -> np.ndarray:
        """(query, match) pairs the back end kept (appearance-only: the method's), shape (K, 2), int."""
        if self.result is None:
            return np.asarray([(h.query, h.match) for h in self.hypotheses], dtype=int).reshape(-1, 2)
        pairs = [(c.j, c.i) for c, ok in zip(self.graph.loops, self.result.loop_accepted, strict=True) if ok]
        return np.asarray(pairs, dtype=int).reshape(-1, 2)


def _notify(observers: Iterable[PipelineObserver], event: str, *args) -> None:
    for observer in observers:
        handler = getattr(observer, event, None)
        if handler is not None:
            handler(*args)


def _source(sequence: Sequence) -> str:
    return str(sequence.provenance.get("path", sequence.name))


@dataclass(frozen=True)
class FrontendResult:
    """What the loop-closure method made of a sequence (``loopgraph detect`` stops here).

    Attributes
    ----------
    stamps : ndarray, shape (N,)
        Frame times [s].
    detections : list of LoopDetection
        The method's answer to each query frame (every scored candidate).
    hypotheses : list of LoopHypothesis
        The method's final loop decisions (``finish``).
    frame_seconds : ndarray, shape (N,)
        Wall time of each ``observe`` call [s]: reading the frame's data, features and
        retrieval included.
    finish_seconds : float
        Wall time of ``finish`` [s].
    """

    stamps: np.ndarray
    detections: list[LoopDetection]
    hypotheses: list[LoopHypothesis]
    frame_seconds: np.ndarray
    finish_seconds: float


def run_frontend(
    sequence: Sequence,
    method: LoopClosureMethod,
    observers: Iterable[PipelineObserver] = (),
    on_frame: Callable[[Frame], None] | None = None,
) -> FrontendResult:
    """Feed every frame of ``sequence`` to ``method``; the observers hear each frame and answer.

    ``on_frame`` (the pipeline's odometry check) runs on each frame before the method sees it.

    Raises
    ------
    DataError
        The sequence is empty.
    """
    observers = tuple(observers)
    if len(sequence) == 0:
        raise DataError(_source(sequence), "empty sequence: no frames")
    stamps, seconds = [], []
    detections: list[LoopDetection] = []
    for frame in sequence.frames:
        if on_frame is not None:
            on_frame(frame)
        stamps.append(frame.stamp)
        _notify(observers, "on_frame", frame, frame.odometry)
        tick = time.perf_counter()
        detection = method.observe(frame)
        seconds.append(time.perf_counter() - tick)
        detections.append(detection)
        _notify(observers, "on_detection", detection)
    tick = time.perf_counter()
    hypotheses = method.finish()
    finish_seconds = time.perf_counter() - tick
    return FrontendResult(
        np.asarray(stamps, dtype=np.float64), detections, hypotheses, np.asarray(seconds), finish_seconds
    )


class BackendSolution(NamedTuple):
    """What ``build_and_solve`` returns.

    Attributes
    ----------
    graph : PoseGraph
        The pose graph solved (from the corrected odometry when the heading bias was taken out).
    result : OptimizationResult
    heading_bias : HeadingBias or None
        The estimate taken out of the odometry; None when ``heading_bias`` is off or the run is
        not SE(2).
    """

    graph: PoseGraph
    result: OptimizationResult
    heading_bias: HeadingBias | None


def build_and_solve(
    odometry: np.ndarray, hypotheses: Iterable[LoopHypothesis], stamps: np.ndarray, config: BackendConfig
) -> BackendSolution:
    """The back end of a run: the pose graph of the odometry and the loops, solved as configured.

    Parameters
    ----------
    odometry : ndarray, shape (N, 3, 3) or (N, 4, 4)
        Odometry ``T_odom_body`` per frame.
    hypotheses : iterable of LoopHypothesis
        The loops handed to the back end (those without a pose give no constraint).
    stamps : ndarray, shape (N,)
        Frame times [s].
    config : BackendConfig
        The odometry noise it states (``backend.odometry_covariance.odometry_noise``), the
        heading bias taken out of SE(2) odometry first (``heading_bias``:
        ``backend.heading_bias``; the graph then starts from the corrected odometry) and the solve.
    """
    odometry, hypotheses = np.asarray(odometry, dtype=np.float64), list(hypotheses)
    estimate = None
    if config.heading_bias and odometry.shape[1:] == (3, 3):
        odometry, noise, estimate = debiased_odometry(odometry, tuple(loop_constraints(hypotheses)), config)
        log.info("heading bias %.5f +- %.5f rad/m (%d of %d loops fit it)", estimate.bias, estimate.sigma,
                 int(estimate.inliers.sum()), len(estimate.inliers))  # fmt: skip
    else:
        noise = odometry_noise(odometry, config)
    graph = build_pose_graph(odometry, noise, hypotheses, stamps)
    log.info("pose graph: %d nodes, %d loop candidates", len(graph), len(graph.loops))
    return BackendSolution(graph, solve(graph, config), estimate)


def run_pipeline(
    sequence: Sequence,
    method: LoopClosureMethod,
    config: BackendConfig | None = None,
    observers: Iterable[PipelineObserver] = (),
    finish: Callable[[PipelineResult], Mapping[str, Any]] | None = None,
    loop_filter: DsFilterConfig | None = None,
) -> PipelineResult:
    """Process ``sequence`` with ``method`` and the back end.

    Parameters
    ----------
    sequence : Sequence
        Frames with odometry.
    method : LoopClosureMethod
    config : BackendConfig, optional
        Default ``BackendConfig()``.
    observers : iterable of PipelineObserver
        Each hears every event, ``on_finished`` last.
    finish : callable, optional
        Called with the result before ``on_finished``; what it returns (e.g. the written
        outputs and their metrics) is what the observers get in ``on_finished``.
    loop_filter : DsFilterConfig, optional
        Run the Dempster-Shafer filter (``frontend.evidence.ds_filter``, with the run's odometry)
        on the method's hypotheses; only those it keeps reach the pose graph. None: all do.

    A sequence without odometry (``"odometry"`` not among its sensors) is run appearance-only
    when the method builds a topological map of its own (``appearance_map``): the method's map is
    the result's topology and there is no pose graph, solve or filter.

    Raises
    ------
    DataError
        The sequence is empty, or a frame lacks odometry (and the method cannot run
        appearance-only).
    """
    config = config if config is not None else BackendConfig()
    observers = tuple(observers)
    start = time.perf_counter()
    _notify(observers, "on_start", sequence, {"backend": config, "method": method.config})
    if "odometry" not in sequence.sensors and hasattr(method, "appearance_map"):
        run = _appearance_only(sequence, method, observers, start)
        outputs = dict(finish(run)) if finish is not None else {}
        _notify(observers, "on_finished", outputs)
        return run
    odometry, truth = [], []

    def collect(frame: Frame) -> None:
        if frame.odometry is None:
            hint = f"; method {method.name} needs odometry (appearance-map, gist and hog run without)"
            if hasattr(method, "appearance_map"):
                hint = ""
            raise DataError(_source(sequence), f"frame {frame.index} has no odometry{hint}")
        odometry.append(frame.odometry)
        truth.append(frame.ground_truth)

    front = run_frontend(sequence, method, observers, collect)
    detections, hypotheses = front.detections, front.hypotheses
    odometry_arr = np.asarray(odometry, dtype=np.float64)
    proposed = filtered = None
    if loop_filter is not None:
        proposed, filtered = hypotheses, ds_filter(hypotheses, loop_filter, odometry_arr)
        hypotheses = list(filtered.kept)
        _notify(observers, "on_filtered", proposed, filtered, loop_filter)
        log.info("ds filter: %d of %d hypotheses kept", len(hypotheses), len(proposed))
    frontend_done = time.perf_counter()

    stamps_arr = front.stamps
    graph, result, heading_bias = build_and_solve(odometry_arr, hypotheses, stamps_arr, config)
    _notify(observers, "on_optimized", graph, result)
    backend_done = time.perf_counter()

    accepted = [(c.i, c.j) for c, ok in zip(graph.loops, result.loop_accepted, strict=True) if ok]
    topology = build_topology(result.poses, accepted, config.place_radius)
    _notify(observers, "on_topology", topology)
    end = time.perf_counter()

    ground_truth = None if any(t is None for t in truth) else np.asarray(truth, dtype=np.float64)
    timing = {
        "frontend": frontend_done - start,
        "backend": backend_done - frontend_done,
        "topology": end - backend_done,
        "total": end - start,
    }
    run = PipelineResult(
        stamps_arr, odometry_arr, result.poses, ground_truth, detections, hypotheses, graph, result,
        topology, timing, proposed, filtered, heading_bias,
    )  # fmt: skip
    outputs = dict(finish(run)) if finish is not None else {}
    _notify(observers, "on_finished", outputs)
    return run


def _appearance_only(
    sequence: Sequence, method: LoopClosureMethod, observers: tuple, start: float
) -> PipelineResult:
    """The method alone; its own topological map is the result's topology (no metric part)."""
    front = run_frontend(sequence, method, observers)
    frontend_done = time.perf_counter()
    topology = topology_from_appearance(method.appearance_map())  # type: ignore[attr-defined]
    _notify(observers, "on_topology", topology)
    end = time.perf_counter()
    places = topology.graph.number_of_nodes()
    log.info("appearance-only run: %d places, %d loops", places, len(front.hypotheses))
    timing = {"frontend": frontend_done - start, "backend": 0.0, "topology": end - frontend_done,
              "total": end - start}  # fmt: skip
    return PipelineResult(
        front.stamps, None, None, None, front.detections, list(front.hypotheses), None, None, topology, timing
    )
