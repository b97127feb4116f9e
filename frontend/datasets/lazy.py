"""The read-only lazy frame sequence every dataset reader hands out.

A subclass says how many frames there are (``__len__``) and how to build frame ``i``
(``_frame``); this base does the indexing: ints, negative ints from the end, and slices
(a list of frames), so that ``len()`` and the poses stay cheap while images load on access.
"""

from __future__ import annotations

import operator
from abc import abstractmethod
from collections.abc import Iterator
from collections.abc import Sequence as SequenceABC
from typing import overload

from loopgraph.frontend.types import Frame

__all__ = ["LazyFrames"]


class LazyFrames(SequenceABC):
    """Frames built on access; see the module docstring."""

    @abstractmethod
    def __len__(self) -> int: ...

    @abstractmethod
    def _frame(self, index: int) -> Frame:
        """Build frame ``index`` (0 <= index < len)."""

    @overload
    def __getitem__(self, index: int) -> Frame: ...

    @overload
    def __getitem__(self, index: slice) -> list[Frame]: ...

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self._frame(i) for i in range(*index.indices(len(self)))]
        i = operator.index(index)
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(f"frame {index} out of range for {len(self)} frames")
        return self._frame(i)

    def __iter__(self) -> Iterator[Frame]:
        return (self._frame(i) for i in range(len(self)))
