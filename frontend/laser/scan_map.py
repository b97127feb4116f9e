"""The scans ``laser-bayes`` has mapped, one slot each, and their place in the map space (eqs. 1-4).

Per slot: the frame index, the submap and node labels of ``segmentation``, the ranges and the
eigenframe (the ranges projected onto the current map space, ``pca_space``). The arrays grow in
place (capacity doubled when full: amortised O(1) a scan, where rebuilding them from lists costs
O(N) a scan); a new submap rebuilds the map space from the exact scatter and projects every scan
again. The submap sums of the mapped frames (``submap_model.submap_sums``) are kept between
scans and only the frames mapped since are added, bit for bit the same sums.
"""

from __future__ import annotations

import time

import numpy as np

from loopgraph.frontend.laser.pca_space import MapSpace, ScanScatter, project
from loopgraph.frontend.laser.submap_model import SubmapSums, add_frames, submap_sums

__all__ = ["ScanMap"]


def _grown(buffer: np.ndarray, count: int, row) -> np.ndarray:
    """``buffer`` with ``row`` written at ``count``, its capacity doubled when full."""
    if count == len(buffer):
        grown = np.zeros((max(256, 2 * len(buffer)), *buffer.shape[1:]), dtype=buffer.dtype)
        grown[:count] = buffer[:count]
        buffer = grown
    buffer[count] = row
    return buffer


def _view(rows: np.ndarray) -> np.ndarray:
    """``rows`` as a read-only view."""
    view = rows.view()
    view.flags.writeable = False
    return view


class ScanMap:
    """The mapped scans by slot (see the module docstring).

    Attributes
    ----------
    slots : int
        Scans added.
    space : MapSpace or None
        The current map space (None before the first scan).
    """

    def __init__(self, dimension: int) -> None:
        self.dimension = dimension
        self.slots = 0
        self.space: MapSpace | None = None
        self._scatter: ScanScatter | None = None
        self._index = np.zeros(0, dtype=np.int64)
        self._submap = np.zeros(0, dtype=np.intp)
        self._node = np.zeros(0, dtype=np.intp)
        self._ranges = np.zeros((0, 0))
        self._eigen = np.zeros((0, 0))
        # the mapped frames' submap sums: (frames summed, the map space of their eigenframes, sums)
        self._sums: tuple[int, MapSpace | None, SubmapSums | None] = (0, None, None)

    def add(
        self, frame_index: int, submap: int, node: int, ranges: np.ndarray, new_submap: bool
    ) -> float | None:
        """Store one scan's slot; with ``new_submap`` (or for the first scan) rebuild the map space.

        Returns the seconds the rebuild took, None without one.

        Raises
        ------
        ValueError
            The scan's beam count differs from the first scan's.
        """
        if self._scatter is None:
            self._scatter = ScanScatter(len(ranges))
            self._ranges = np.zeros((0, len(ranges)))
        elif len(ranges) != self._scatter.beams:
            raise ValueError(
                f"method laser-bayes needs a fixed beam count: {self._scatter.beams} then "
                f"{len(ranges)} (frame {frame_index})"
            )
        self._scatter.add(ranges)
        slot = self.slots
        self.slots += 1
        self._index = _grown(self._index, slot, frame_index)
        self._submap = _grown(self._submap, slot, submap)
        self._node = _grown(self._node, slot, node)
        self._ranges = _grown(self._ranges, slot, ranges)
        if not (new_submap or self.space is None):
            self._eigen = _grown(self._eigen, slot, project(ranges, self.space))
            return None
        start = time.perf_counter()
        self.space = self._scatter.space(self.dimension)
        eigen = project(self._ranges[: slot + 1], self.space)
        self._eigen = np.zeros((len(self._ranges), eigen.shape[1]))
        self._eigen[: slot + 1] = eigen
        return time.perf_counter() - start

    @property
    def frame_indices(self) -> np.ndarray:
        """Frame index of each slot, shape (S,), int (a read-only view)."""
        return _view(self._index[: self.slots])

    @property
    def submap_labels(self) -> np.ndarray:
        """Submap of each slot, shape (S,), int (a read-only view)."""
        return _view(self._submap[: self.slots])

    @property
    def node_labels(self) -> np.ndarray:
        """Node of each slot (non-decreasing: a node's slots are consecutive), shape (S,), int."""
        return _view(self._node[: self.slots])

    @property
    def eigenframes(self) -> np.ndarray:
        """Eigenframe of each slot in the current map space, shape (S, K) (a read-only view)."""
        return _view(self._eigen[: self.slots])

    def frame_index(self, slot: int) -> int:
        """The frame index of ``slot``."""
        return int(self._index[slot])

    def submap_sums(self, n_mapped: int, submaps: int) -> SubmapSums:
        """``submap_sums`` of the first ``n_mapped`` slots over ``submaps`` submaps, kept between
        calls: the slots mapped since are added (``add_frames``); after a rebuild of the map
        space (new eigenframes) all are summed anew."""
        W, labels = self._eigen[:n_mapped], self._submap[:n_mapped]
        rows, space, totals = self._sums
        if totals is None or space is not self.space or rows > n_mapped:
            totals = submap_sums(W, labels, submaps)
        else:
            totals = add_frames(totals, W[rows:], labels[rows:], submaps)
        self._sums = (n_mapped, self.space, totals)
        return totals
