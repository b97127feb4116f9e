"""Events the pipeline reports while it runs, and the observer that ignores them.

A recorder (``eval.recording``) or a progress bar implements any subset of these methods;
the pipeline calls every one of them on each observer it was given.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from loopgraph.backend.pose_graph import OptimizationResult, PoseGraph
from loopgraph.frontend.evidence.ds_filter import DsFilterConfig, DsFilterResult
from loopgraph.frontend.types import Frame, LoopDetection, LoopHypothesis, Sequence

__all__ = ["PipelineObserver", "NullObserver"]


class PipelineObserver(Protocol):
    """What the pipeline tells its observers, in this order."""

    def on_start(self, sequence: Sequence, config: dict[str, Any]) -> None:
        """Before the first frame."""

    def on_frame(self, frame: Frame, T_odom_body: np.ndarray) -> None:
        """A frame was read; ``T_odom_body`` (3, 3) is its odometry pose."""

    def on_detection(self, detection: LoopDetection) -> None:
        """The loop-closure method answered the query ``detection.query``."""

    def on_filtered(
        self, proposed: list[LoopHypothesis], filtered: DsFilterResult, config: DsFilterConfig
    ) -> None:
        """The DS filter stage (``[filter] name = "ds"``) decided the method's hypotheses
        ``proposed``: ``filtered.evidence`` and ``filtered.passed`` in their order."""

    def on_optimized(self, graph: PoseGraph, result: OptimizationResult) -> None:
        """The back end solved ``graph``."""

    def on_topology(self, topology: Any) -> None:
        """The topological map (``backend.topology.TopologicalMap``) was derived."""

    def on_finished(self, outputs: dict[str, Any]) -> None:
        """The run is complete; ``outputs`` is what the pipeline's ``finish`` returned (for
        ``loopgraph.process``: ``metrics`` and, when written, ``out``), else empty."""


class NullObserver:
    """The default observer: does nothing."""

    def on_start(self, sequence, config) -> None:  # noqa: D102
        pass

    def on_frame(self, frame, T_odom_body) -> None:  # noqa: D102
        pass

    def on_detection(self, detection) -> None:  # noqa: D102
        pass

    def on_filtered(self, proposed, filtered, config) -> None:  # noqa: D102
        pass

    def on_optimized(self, graph, result) -> None:  # noqa: D102
        pass

    def on_topology(self, topology) -> None:  # noqa: D102
        pass

    def on_finished(self, outputs) -> None:  # noqa: D102
        pass
