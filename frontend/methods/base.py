"""The interface every loop-closure method implements."""

from __future__ import annotations

from typing import Any, ClassVar, Protocol, runtime_checkable

from loopgraph.frontend.config import config_from_mapping
from loopgraph.frontend.types import Frame, LoopDetection, LoopHypothesis

__all__ = ["LoopClosureMethod", "config_from_mapping"]


@runtime_checkable
class LoopClosureMethod(Protocol):
    """An online loop-closure detector.

    ``observe`` answers a query frame against the frames inserted so far, then inserts it;
    ``finish`` returns the final decisions (batch methods decide there); ``reset`` forgets
    everything. ``config`` is the method's frozen config dataclass.

    A method whose model holds for some camera models only says so in a class attribute
    ``cameras`` (a tuple of ``frontend.types.CAMERA_MODELS``; absent: any frame). It still runs on
    other frames (with a warning); ``fusion`` gives it no say there (``member_models_frame``).
    """

    name: ClassVar[str]
    config: Any

    def observe(self, frame: Frame) -> LoopDetection: ...

    def finish(self) -> list[LoopHypothesis]: ...

    def reset(self) -> None: ...
