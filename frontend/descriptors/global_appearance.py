"""One interface for the global-appearance descriptors of a panorama: ``fs``, ``gist``, ``hog`` (seed 003).

A method picks its descriptor by name (``make_descriptor``). Every descriptor turns a panorama
into a ``Description``: a heading-invariant unit-norm ``vector`` (compared by the Euclidean
distance of the paper's eq. 1) and ``heading_data`` from which ``relative_heading`` recovers the
yaw of one view in the other's frame:

- ``fs`` (``fourier_signature``): per-row DFT coefficients; the vector is their magnitudes, the
  heading comes from their phases (shift theorem). Components: coefficients per row.
- ``gist`` (``gist``): Gabor energies over horizontal bands; the heading is the circular column
  shift aligning the energies of vertical column cells. Components: bands.
- ``hog`` (``hog``): gradient-orientation histograms over horizontal cells; heading as for gist.
  Components: cells.

The "number of components" is the knob of the paper's Fig. 2 for each.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from loopgraph.frontend.descriptors import fourier_signature as fs
from loopgraph.frontend.descriptors.column_shift import shift_heading
from loopgraph.frontend.descriptors.gist import gist
from loopgraph.frontend.descriptors.hog import hog

__all__ = ["DESCRIPTORS", "DEFAULT_COMPONENTS", "Description", "PanoramaDescriptor", "make_descriptor"]

DESCRIPTORS = ("fs", "gist", "hog")
DEFAULT_COMPONENTS = {"fs": 32, "gist": 4, "hog": 8}
"""fs: the paper's worked example (32 per row); gist and hog: the middle of the benchmark's sweep
(``docs/benchmarks/paya.md``)."""


@dataclass(frozen=True)
class Description:
    """A panorama as one descriptor sees it.

    Attributes
    ----------
    vector : ndarray, shape (D,), float64
        Heading-invariant, unit Euclidean norm.
    heading_data : ndarray
        fs: the signature, (H, k) complex; gist / hog: the column profile, (F, C) float.
    """

    vector: np.ndarray
    heading_data: np.ndarray


@dataclass(frozen=True)
class PanoramaDescriptor:
    """A global-appearance descriptor by name, with its number of components.

    Attributes
    ----------
    name : str
        One of ``DESCRIPTORS``.
    components : int
        fs: DFT coefficients per row; gist: horizontal bands; hog: horizontal cells.
    """

    name: str
    components: int

    def __post_init__(self) -> None:
        if self.name not in DESCRIPTORS:
            raise ValueError(f"unknown descriptor {self.name!r}; choose one of {', '.join(DESCRIPTORS)}")
        if isinstance(self.components, bool) or not isinstance(self.components, int) or self.components < 1:
            raise ValueError(f"descriptor components must be an integer >= 1, got {self.components!r}")

    def describe(self, image: np.ndarray) -> Description:
        """The description of a panorama, (H, W) or (H, W, 3) uint8."""
        if self.name == "fs":
            signature = fs.fourier_signature(image, self.components)
            return Description(fs.signature_magnitudes(signature), signature)
        vector, profile = (gist if self.name == "gist" else hog)(image, self.components)
        return Description(vector, profile)

    def relative_heading(self, query: Description, match: Description) -> tuple[float, float]:
        """Yaw of the query view in the match view's frame [rad] in [-pi, pi), and the peak's sharpness."""
        if self.name == "fs":
            return fs.relative_heading(query.heading_data, match.heading_data)
        return shift_heading(query.heading_data, match.heading_data)


def make_descriptor(name: str, components: int | None = None) -> PanoramaDescriptor:
    """The descriptor ``name`` with ``components`` (None: ``DEFAULT_COMPONENTS[name]``)."""
    if name not in DESCRIPTORS:
        raise ValueError(f"unknown descriptor {name!r}; choose one of {', '.join(DESCRIPTORS)}")
    return PanoramaDescriptor(name, DEFAULT_COMPONENTS[name] if components is None else int(components))
