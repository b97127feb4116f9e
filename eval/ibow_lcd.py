"""iBoW-LCD's published per-frame output (Garcia-Fidalgo & Ortiz 2018): read it, turn it into candidates.

An external detector's output, scored by ``eval.loop_metrics.evaluate_loops`` under the same
convention as our methods' detections (see that module).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from loopgraph.frontend.errors import DataError
from loopgraph.frontend.textfile import read_lines

__all__ = ["IbowLcdOutput", "read_ibow_lcd", "ibow_lcd_scores"]


@dataclass(frozen=True)
class IbowLcdOutput:
    """iBoW-LCD's per-frame output (one line per frame, frame k on line k + 1).

    Attributes
    ----------
    island_start, island_end : ndarray, shape (N,), int
        Frame range of the best-matching island; both 0 when there is none.
    match : ndarray, shape (N,), int
        Best matching frame of the island.
    overlaps_previous : ndarray, shape (N,), bool
        The island overlaps the previous frame's (iBoW-LCD's temporal consistency).
    inliers : ndarray, shape (N,), int
        RANSAC inliers of the epipolar check against ``match``.
    vocabulary : ndarray, shape (N,), int
        Visual words in the index.
    milliseconds : ndarray, shape (N,)
        Processing time of the frame.
    """

    island_start: np.ndarray
    island_end: np.ndarray
    match: np.ndarray
    overlaps_previous: np.ndarray
    inliers: np.ndarray
    vocabulary: np.ndarray
    milliseconds: np.ndarray

    def __len__(self) -> int:
        return len(self.match)

    @property
    def has_island(self) -> np.ndarray:
        """Frames with an island, shape (N,), bool."""
        return ~((self.island_start == 0) & (self.island_end == 0))

    def consecutive(self) -> np.ndarray:
        """Run length of consecutive overlapping islands ending at each frame, shape (N,), int."""
        out = np.zeros(len(self), dtype=np.int64)
        run = 0
        for k, (has, overlap) in enumerate(zip(self.has_island, self.overlaps_previous, strict=True)):
            run = run + 1 if (has and overlap) else 0
            out[k] = run
        return out


def read_ibow_lcd(path: str | Path) -> IbowLcdOutput:
    """Parse iBoW-LCD's per-frame output: 7 tab- or space-separated numbers per line.

    Raises
    ------
    DataError
        Naming file and line: missing file, a line without 7 numbers, or no line at all.
    """
    path = Path(path)
    lines = read_lines(path)
    rows = []
    for number, line in enumerate(lines, start=1):
        fields = line.split()  # the file ends every line with a tab
        if not fields:
            continue
        if len(fields) != 7:
            raise DataError(path, f"expected 7 columns, got {len(fields)}", number)
        try:
            rows.append([float(f) for f in fields])
        except ValueError as exc:
            raise DataError(path, f"not a number: {exc}", number) from None
    if not rows:
        raise DataError(path, "no lines")
    a = np.array(rows)
    ints = a[:, :6].astype(np.int64)
    return IbowLcdOutput(ints[:, 0], ints[:, 1], ints[:, 2], ints[:, 3] != 0, ints[:, 4], ints[:, 5], a[:, 6])


def ibow_lcd_scores(
    output: IbowLcdOutput, min_consecutive: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Candidate pairs ``(queries, matches, scores)`` of an iBoW-LCD run, scored by RANSAC inliers.

    Every frame with an island and a match before it is a candidate, its island's best frame the
    match. Its score is the inlier count when iBoW-LCD verified it, and 0 ("no loop", see the
    module docstring) when it did not: no inlier, or, with ``min_consecutive``, a run of
    overlapping islands too short for iBoW-LCD's temporal-consistency gate. Such a frame is not
    dropped: it claims its match only at the threshold 0.

    Parameters
    ----------
    output : IbowLcdOutput
    min_consecutive : int or None
        iBoW-LCD's ``min_consecutive_loops``: a frame counts as verified only when its run of
        consecutive overlapping islands exceeds this; None applies no temporal gate.

    Returns
    -------
    queries, matches : ndarray, shape (K,), int
    scores : ndarray, shape (K,), float64
        Inliers, or 0 where unverified.
    """
    candidate = output.has_island & (output.match < np.arange(len(output)))
    verified = output.inliers > 0
    if min_consecutive is not None:
        verified &= output.consecutive() > min_consecutive
    queries = np.nonzero(candidate)[0]
    scores = np.where(verified, output.inliers, 0).astype(np.float64)
    return queries, output.match[candidate], scores[candidate]
