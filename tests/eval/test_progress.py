"""The progress bar: redraws in place on a terminal, ends its line once."""

from __future__ import annotations

import io

from loopgraph.eval.progress import ProgressBar
from loopgraph.frontend.types import LoopDetection


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_run_without_a_solve_ends_the_bar_line_once() -> None:
    stream = Terminal()
    bar = ProgressBar(None, stream=stream)
    bar.on_start(range(3), {})
    for k in range(3):
        bar.on_detection(LoopDetection(k))
    bar.on_finished({})
    bar.on_finished({})
    text = stream.getvalue()
    assert text.count("\r") == 3 and "3/3 frames" in text
    assert text.endswith("\n") and not text.endswith("\n\n")  # ended, once


def test_off_a_terminal_it_prints_tenths() -> None:
    stream = io.StringIO()
    bar = ProgressBar(20, stream=stream)
    for k in range(20):
        bar.on_detection(LoopDetection(k))
    assert len(stream.getvalue().splitlines()) == 11  # 0/10 .. 10/10
