"""The processing pipeline: frames → loop-closure method → pose graph → solve → topology.

Pure orchestration: every stage is a library call, every event goes to the observers
(``backend.observer``), and nothing is written here — ``eval.outputs`` writes the results.
Every frame is a keyframe in this version (no keyframe selection yet).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from loopgraph.backend.gtsam_adapter import ROBUST_OPTIONS, optimize
from loopgraph.backend.observer import PipelineObserver
from loopgraph.backend.pose_graph import OptimizationResult, PoseGraph, build_pose_graph
from loopgraph.backend.topology import TopologicalMap, build_topology
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.methods.base import LoopClosureMethod
from loopgraph.frontend.types import LoopDetection, LoopHypothesis, Sequence

__all__ = ["BackendConfig", "PipelineResult", "run_pipeline"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class BackendConfig:
    """Parameters of the back end.

    Attributes
    ----------
    robust : str
        Robust option of ``backend.gtsam_adapter.optimize``.
    odometry_sigmas : tuple of float
        Standard deviation of one odometry increment (x [m], y [m], theta [rad]).
    max_iterations : int
        Solver iteration limit.
    place_radius : float
        Radius of a place of the topological map [m].
    """

    robust: str = "gnc"
    odometry_sigmas: tuple[float, float, float] = (0.02, 0.02, 0.01)
    max_iterations: int = 100
    place_radius: float = 1.5

    def __post_init__(self) -> None:
        if self.robust not in ROBUST_OPTIONS:
            raise ValueError(f"unknown robust option {self.robust!r}; available: {', '.join(ROBUST_OPTIONS)}")
        if len(self.odometry_sigmas) != 3 or min(self.odometry_sigmas) <= 0:
            raise ValueError(f"odometry_sigmas must be three positive numbers, got {self.odometry_sigmas}")
        if self.max_iterations < 1 or self.place_radius <= 0:
            raise ValueError("max_iterations must be >= 1 and place_radius > 0")


@dataclass(frozen=True)
class PipelineResult:
    """Everything a run produced.

    Attributes
    ----------
    stamps : ndarray, shape (N,)
        Frame times [s].
    odometry : ndarray, shape (N, 3, 3)
        Odometry poses ``T_odom_body``.
    optimized : ndarray, shape (N, 3, 3)
        Optimised poses ``T_world_body``.
    ground_truth : ndarray or None, shape (N, 3, 3)
        Reference poses when every frame has one.
    detections : list of LoopDetection
        The method's answer to each query frame.
    hypotheses : list of LoopHypothesis
        The method's final loop hypotheses (before the back end's decision).
    graph : PoseGraph
    result : OptimizationResult
    topology : TopologicalMap
    timing : dict of str to float
        Wall time of the stages [s]: ``frontend``, ``backend``, ``topology``, ``total``.
    """

    stamps: np.ndarray
    odometry: np.ndarray
    optimized: np.ndarray
    ground_truth: np.ndarray | None
    detections: list[LoopDetection]
    hypotheses: list[LoopHypothesis]
    graph: PoseGraph
    result: OptimizationResult
    topology: TopologicalMap
    timing: dict[str, float] = field(default_factory=dict)

    def accepted_loops(self) -> np.ndarray:
        """(query, match) pairs the back end kept, shape (K, 2), int."""
        pairs = [(c.j, c.i) for c, ok in zip(self.graph.loops, self.result.loop_accepted, strict=True) if ok]
        return np.asarray(pairs, dtype=int).reshape(-1, 2)


def _notify(observers: Iterable[PipelineObserver], event: str, *args) -> None:
    for observer in observers:
        handler = getattr(observer, event, None)
        if handler is not None:
            handler(*args)


def _source(sequence: Sequence) -> str:
    return str(sequence.provenance.get("path", sequence.name))


def run_pipeline(
    sequence: Sequence,
    method: LoopClosureMethod,
    config: BackendConfig = BackendConfig(),
    observers: Iterable[PipelineObserver] = (),
) -> PipelineResult:
    """Process ``sequence`` with ``method`` and the back end.

    Raises
    ------
    DataError
        The sequence is empty or a frame lacks odometry.
    """
    observers = tuple(observers)
    if len(sequence) == 0:
        raise DataError(_source(sequence), "empty sequence: no frames")
    start = time.perf_counter()
    _notify(observers, "on_start", sequence, {"backend": config, "method": method.config})

    stamps, odometry, truth = [], [], []
    detections: list[LoopDetection] = []
    for frame in sequence.frames:
        if frame.odometry is None:
            raise DataError(_source(sequence), f"frame {frame.index} has no odometry")
        stamps.append(frame.stamp)
        odometry.append(frame.odometry)
        truth.append(frame.ground_truth)
        _notify(observers, "on_frame", frame, frame.odometry)
        detection = method.observe(frame)
        detections.append(detection)
        _notify(observers, "on_detection", detection)
    hypotheses = method.finish()
    frontend_done = time.perf_counter()

    stamps_arr = np.asarray(stamps, dtype=np.float64)
    odometry_arr = np.asarray(odometry, dtype=np.float64)
    graph = build_pose_graph(odometry_arr, np.asarray(config.odometry_sigmas), hypotheses, stamps_arr)
    log.info("pose graph: %d nodes, %d loop candidates", len(graph), len(graph.loops))
    result = optimize(graph, config.robust, max_iterations=config.max_iterations)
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
    return PipelineResult(
        stamps_arr, odometry_arr, result.poses, ground_truth, detections, hypotheses, graph, result,
        topology, timing,
    )
