"""Outlier rejection: a stage before the solver that decides which loop candidates to keep.

Kimera-RPGO's shape: the rejection stage sees the whole pose graph and returns a mask over its
loops; the solver then works on the kept ones only (``backend.gtsam_adapter.optimize``'s
``keep``), robust kernels or GNC handling what is left. Pure numpy / networkx: no gtsam here.

Stages (``REJECTIONS``)
-----------------------
``"none"``
    Keeps every loop.
``"pcm"``
    Pairwise consistency maximisation (``backend.pcm``, Mangelson et al. 2018): the largest set
    of loops that agree pairwise with each other and with odometry, at the chi-square
    probability ``probability``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Protocol

import numpy as np

from loopgraph.backend.pose_graph import PoseGraph

__all__ = ["REJECTIONS", "OutlierRejection", "KeepAll", "PairwiseConsistency", "make_rejection"]


class OutlierRejection(Protocol):
    """What a rejection stage does: look at the graph, say which loops to keep."""

    name: ClassVar[str]

    def reject(self, graph: PoseGraph) -> np.ndarray:
        """Kept-loop mask, shape (L,) bool, in ``graph.loops`` order."""


@dataclass(frozen=True)
class KeepAll:
    """The stage that rejects nothing."""

    name: ClassVar[str] = "none"

    def reject(self, graph: PoseGraph) -> np.ndarray:
        """Every loop kept, shape (L,) bool."""
        return np.ones(len(graph.loops), dtype=bool)


@dataclass(frozen=True)
class PairwiseConsistency:
    """PCM: keep the maximum clique of pairwise-consistent loops.

    Attributes
    ----------
    probability : float
        Chi-square probability of the pairwise gate, in (0, 1).
    """

    name: ClassVar[str] = "pcm"
    probability: float = 0.99

    def __post_init__(self) -> None:
        if not 0.0 < self.probability < 1.0:
            raise ValueError(f"pcm probability must be in (0, 1), got {self.probability}")

    def reject(self, graph: PoseGraph) -> np.ndarray:
        """Kept-loop mask, shape (L,) bool (no loops: an empty mask)."""
        from loopgraph.backend.pcm import pcm_inliers

        if not graph.loops:
            return np.zeros(0, dtype=bool)
        return np.asarray(pcm_inliers(graph, self.probability), dtype=bool)


REJECTIONS: dict[str, type] = {"none": KeepAll, "pcm": PairwiseConsistency}


def make_rejection(name: str, probability: float = 0.99) -> OutlierRejection:
    """The rejection stage ``name`` (``probability`` is PCM's gate)."""
    if name not in REJECTIONS:
        raise ValueError(f"unknown outlier rejection {name!r}; choose one of {', '.join(REJECTIONS)}")
    return PairwiseConsistency(probability) if name == "pcm" else KeepAll()
