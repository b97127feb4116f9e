"""A progress bar on standard error, as a pipeline observer."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["ProgressBar"]


class ProgressBar:
    """Shows frames processed, rate and loops found; redraws in place on a terminal.

    Off a terminal (logs, CI) it prints a line at every tenth of the run instead.
    """

    def __init__(self, total: int | None = None, stream: TextIO | None = None, width: int = 30) -> None:
        # None: the sequence's length, told by the pipeline's on_start
        self.total = max(int(total), 1) if total is not None else None
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.done = 0
        self.loops = 0
        self._start = time.perf_counter()
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last_tenth = -1
        self._ended = False

    def on_start(self, sequence, config) -> None:
        """Take the frame count from the sequence unless one was given."""
        if self.total is None:
            self.total = max(len(sequence), 1)
        self._start = time.perf_counter()

    def _line(self) -> str:
        fraction = min(self.done / self.total, 1.0)
        filled = int(round(fraction * self.width))
        rate = self.done / max(time.perf_counter() - self._start, 1e-9)
        bar = "#" * filled + "-" * (self.width - filled)
        return f"[{bar}] {self.done}/{self.total} frames  {rate:5.1f} fps  {self.loops} loops"

    def on_detection(self, detection) -> None:
        """Count the frame and its accepted loops (those accepted late for earlier frames too), redraw."""
        if self.total is None:
            self.total = 1
        self.done += 1
        self.loops += len(detection.decided)
        if self._tty:
            self.stream.write("\r" + self._line())
            self.stream.flush()
        elif (tenth := 10 * self.done // self.total) != self._last_tenth:
            self._last_tenth = tenth
            self.stream.write(self._line() + "\n")

    def _end_line(self) -> None:
        if self._tty and not self._ended:
            self.stream.write("\n")
        self._ended = True

    def on_optimized(self, graph, result) -> None:
        """End the bar's line and report the solve."""
        self._end_line()
        accepted = int(result.loop_accepted.sum())
        self.stream.write(
            f"optimised {len(graph)} poses with {result.robust}: {accepted}/{len(graph.loops)} loops kept "
            f"in {result.seconds:.2f} s\n"
        )

    def on_finished(self, outputs) -> None:
        """End the bar's line (a run without a solve, as ``detect``, has no ``on_optimized``)."""
        self._end_line()
