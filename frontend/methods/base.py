"""The interface every loop-closure method implements, and config plumbing they share."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar, Protocol, TypeVar, runtime_checkable

from frontend.types import Frame, LoopDetection, LoopHypothesis

__all__ = ["LoopClosureMethod", "config_from_mapping"]

ConfigT = TypeVar("ConfigT")


@runtime_checkable
class LoopClosureMethod(Protocol):
    """An online loop-closure detector.

    ``observe`` answers a query frame against the frames inserted so far, then inserts it;
    ``finish`` returns the final decisions (batch methods decide there); ``reset`` forgets
    everything. ``config`` is the method's frozen config dataclass.
    """

    name: ClassVar[str]
    config: Any

    def observe(self, frame: Frame) -> LoopDetection: ...

    def finish(self) -> list[LoopHypothesis]: ...

    def reset(self) -> None: ...


def config_from_mapping(cls: type[ConfigT], options: Mapping[str, Any] | None) -> ConfigT:
    """Build the frozen config dataclass ``cls`` from a mapping; unknown keys are an error.

    Lists become tuples so that the result stays hashable.
    """
    options = dict(options or {})
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(options) - names)
    if unknown:
        raise ValueError(
            f"unknown option(s) for {cls.__name__}: {', '.join(unknown)}; known: {sorted(names)}"
        )
    options = {k: tuple(v) if isinstance(v, list) else v for k, v in options.items()}
    return cls(**options)
