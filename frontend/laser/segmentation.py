"""Online segmentation of a scan stream into submaps and fixed-length topological nodes (section 3).

A new submap starts when the vehicle's heading has turned by more than a threshold since the
submap began (an intersection of the road), or when two successive wavelet-compressed scans are
unusually dissimilar (a peak of the paper's Fig. 6 curve: a "new" region). Each submap is cut
into topological nodes of a fixed travelled length (paper: 10 m); nodes are numbered
sequentially over the whole map, and a node never spans two submaps (eq. 12).

The paper gives no numeric threshold for either test. The heading test uses an angle; the
dissimilarity test is scale-free: a peak is a dissimilarity above ``dissimilarity_factor`` times
the median of the recent ones, so the same setting works for 180- and 361-beam scanners and for
indoor and outdoor ranges.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from loopgraph.frontend.laser.wavelet import scan_dissimilarity

__all__ = ["SegmentStep", "Segmenter", "heading_change"]


def heading_change(heading: float, reference: float) -> float:
    """Absolute heading difference wrapped to [0, pi] [rad]."""
    return float(abs((heading - reference + np.pi) % (2.0 * np.pi) - np.pi))


@dataclass(frozen=True)
class SegmentStep:
    """Where one frame went.

    Attributes
    ----------
    submap, node : int
        Submap and topological node ids of the frame (sequential from 0).
    new_submap, new_node : bool
        Whether the frame started a new submap (a shift, ``sh`` of eq. 22) / a new node.
    dissimilarity : float
        Distance of its compressed scan to the previous one (0 for the first frame).
    reason : str
        ``"first"``, ``"heading"``, ``"appearance"``, ``"both"``, ``"node"`` or ``""``.
    """

    submap: int
    node: int
    new_submap: bool
    new_node: bool
    dissimilarity: float
    reason: str


class Segmenter:
    """Online submap and node labelling of a scan stream.

    Parameters
    ----------
    heading_threshold : float
        Heading change since the submap's first frame that starts a new submap [rad].
    dissimilarity_factor : float
        A successive-scan dissimilarity above this multiple of the median of the last
        ``history`` dissimilarities starts a new submap.
    min_submap_frames : int
        Frames a submap holds before it may end (eq. 7 needs at least 2).
    node_length : float
        Travelled distance per topological node, ``phi_node`` of eq. 20 [m].
    history : int
        Number of recent dissimilarities whose median is the reference.
    """

    def __init__(
        self,
        heading_threshold: float,
        dissimilarity_factor: float,
        min_submap_frames: int,
        node_length: float,
        history: int = 100,
    ) -> None:
        self.heading_threshold = heading_threshold
        self.dissimilarity_factor = dissimilarity_factor
        self.min_submap_frames = min_submap_frames
        self.node_length = node_length
        self.history = history
        self.reset()

    def reset(self) -> None:
        """Forget the stream."""
        self._previous: np.ndarray | None = None
        self._recent: deque[float] = deque(maxlen=self.history)
        self._submap = -1
        self._node = -1
        self._submap_frames = 0
        self._submap_heading = 0.0
        self._node_travel = 0.0

    def update(self, compressed: np.ndarray, heading: float, travel: float) -> SegmentStep:
        """Label the next frame.

        Parameters
        ----------
        compressed : ndarray, shape (K,)
            Its wavelet-compressed scan.
        heading : float
            Odometry heading [rad].
        travel : float
            Distance driven since the previous frame [m].
        """
        if self._previous is None:
            self._previous = np.asarray(compressed, dtype=np.float64)
            self._start_submap(heading)
            return SegmentStep(self._submap, self._node, True, True, 0.0, "first")
        d = scan_dissimilarity(compressed, self._previous)
        self._previous = np.asarray(compressed, dtype=np.float64)
        turned = heading_change(heading, self._submap_heading) > self.heading_threshold
        peak = len(self._recent) >= 3 and d > self.dissimilarity_factor * float(np.median(self._recent))
        self._recent.append(d)
        if (turned or peak) and self._submap_frames >= self.min_submap_frames:
            self._start_submap(heading)
            reason = "both" if turned and peak else ("heading" if turned else "appearance")
            return SegmentStep(self._submap, self._node, True, True, d, reason)
        self._submap_frames += 1
        self._node_travel += travel
        if self._node_travel >= self.node_length:
            self._node += 1
            self._node_travel -= self.node_length * np.floor(self._node_travel / self.node_length)
            return SegmentStep(self._submap, self._node, False, True, d, "node")
        return SegmentStep(self._submap, self._node, False, False, d, "")

    def _start_submap(self, heading: float) -> None:
        self._submap += 1
        self._node += 1
        self._submap_frames = 1
        self._submap_heading = heading
        self._node_travel = 0.0
