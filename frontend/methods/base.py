"""The interface every loop-closure method implements."""

from __future__ import annotations

import logging
from typing import Any, ClassVar, Protocol, runtime_checkable

from loopgraph.frontend.config import config_from_mapping
from loopgraph.frontend.types import Frame, LoopDetection, LoopHypothesis

__all__ = ["LoopClosureMethod", "config_from_mapping", "models_frame", "warn_outside_panoramas"]


@runtime_checkable
class LoopClosureMethod(Protocol):
    """An online loop-closure detector.

    ``observe`` answers a query frame against the frames inserted so far, then inserts it;
    ``finish`` returns the final decisions (batch methods decide there); ``reset`` forgets
    everything. ``config`` is the method's frozen config dataclass.

    A method whose model holds for some camera models only says so in a class attribute
    ``cameras`` (a tuple of ``frontend.types.CAMERA_MODELS``; absent: any frame). It still runs on
    other frames (with a warning); ``fusion`` gives it no say there (``models_frame``).
    """

    name: ClassVar[str]
    config: Any

    def observe(self, frame: Frame) -> LoopDetection: ...

    def finish(self) -> list[LoopHypothesis]: ...

    def reset(self) -> None: ...


def models_frame(method, frame: Frame) -> bool:
    """Whether ``method``'s model holds for ``frame``'s camera: its ``cameras`` (class attribute, or
    an instance's) list it, or it has none, or the frame names no camera."""
    cameras = getattr(method, "cameras", None)
    return cameras is None or frame.camera is None or frame.camera in cameras


def warn_outside_panoramas(
    log: logging.Logger, method, frame: Frame, consequence: str, why: str = ""
) -> bool:
    """Warn that ``method`` (a panorama-only model) got a frame of another camera; True when it did.

    A method calls this until it returns True, so that a run warns once.

    Parameters
    ----------
    log : logging.Logger
        The method module's logger.
    method : LoopClosureMethod
        Its ``name`` is in the message.
    frame : Frame
        The frame; no warning when the method models it (``models_frame``).
    consequence : str
        What goes wrong on such a frame (the message's last part).
    why : str, optional
        Which part of the model needs the panorama, in parentheses after the assumption.
    """
    if models_frame(method, frame):
        return False
    log.warning(
        "method %s assumes 360-degree equirectangular panoramas%s; frame %d is %r: %s",
        method.name,
        f" ({why})" if why else "",
        frame.index,
        frame.camera,
        consequence,
    )
    return True
