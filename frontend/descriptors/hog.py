"""Histogram of Oriented Gradients of a panorama over horizontal cells (seed 003; after Amorós et al.).

The paper says only that the window size sets the HOG's size; here, as for gist, the panorama is
divided into *horizontal* cells (bands of rows spanning 360 degrees), each keeping the histogram
of gradient orientations weighted by gradient magnitude: a rotation of the robot shifts the
columns circularly and leaves every cell's histogram unchanged (the gradients themselves do not
turn), so the vector is heading-invariant. The number of cells ("the size of the window": fewer
cells, taller windows) is the "number of components" knob of the paper's Fig. 2; the vector has
``cells * bins`` values.

The same histograms over vertical column cells (``profile``, shape (F, C)) give the heading by
the circular column shift that aligns two profiles (``frontend.descriptors.column_shift``).

Gradients are central differences, circular along the columns (a panorama's first and last
columns are neighbours), replicated at the top and bottom rows; orientations are unsigned in
[0, pi) and vote into the two nearest of ``bins`` bins (linear interpolation), as in Dalal and
Triggs. The whole vector is scaled to unit norm (a global gain change between visits then does
not move it); Dalal and Triggs' per-block normalisation is not used.
"""

from __future__ import annotations

import numpy as np

from loopgraph.frontend.descriptors.column_shift import column_cells
from loopgraph.frontend.descriptors.fourier_signature import to_grey

__all__ = ["orientation_votes", "hog"]


def orientation_votes(image: np.ndarray, bins: int = 8) -> np.ndarray:
    """Per-pixel gradient-magnitude votes into ``bins`` unsigned orientation bins, shape (bins, H, W).

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, 3), uint8
        Equirectangular panorama.
    bins : int
        Orientation bins over [0, pi).
    """
    grey = to_grey(image)
    gx = 0.5 * (np.roll(grey, -1, axis=1) - np.roll(grey, 1, axis=1))
    padded = np.concatenate([grey[:1], grey, grey[-1:]], axis=0)
    gy = 0.5 * (padded[2:] - padded[:-2])
    magnitude = np.hypot(gx, gy)
    position = (np.arctan2(gy, gx) % np.pi) / np.pi * bins - 0.5  # bin centres at integers
    low = np.floor(position)
    frac = position - low
    low = low.astype(np.int64) % bins
    high = (low + 1) % bins
    below, above = magnitude * (1.0 - frac), magnitude * frac
    # one masked pass per bin: cheaper than a scattered add over every pixel
    return np.stack([np.where(low == b, below, 0.0) + np.where(high == b, above, 0.0) for b in range(bins)])


def hog(
    image: np.ndarray, cells: int = 8, column_cells_count: int = 64, bins: int = 8
) -> tuple[np.ndarray, np.ndarray]:
    """Heading-invariant HOG vector and the per-column-cell profile of a panorama.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, 3), uint8
    cells : int
        Horizontal cells (the paper's number of components), 1 <= cells <= H.
    column_cells_count : int
        Column cells of the heading profile.
    bins : int
        Orientation bins.

    Returns
    -------
    vector : ndarray, shape (cells * bins,), float64
        Orientation histogram of each horizontal cell, unit Euclidean norm.
    profile : ndarray, shape (cells * bins, column_cells_count), float64
        The histograms per column cell.
    """
    votes = orientation_votes(image, bins)
    height, width = votes.shape[1:]
    if not 1 <= cells <= height:
        raise ValueError(f"cells must be in [1, {height}], got {cells}")
    edges = np.linspace(0, height, cells + 1).round().astype(int)
    bands = np.add.reduceat(votes, edges[:-1], axis=1) / np.diff(edges)[None, :, None]  # (bins, cells, W)
    bands = bands.transpose(1, 0, 2).reshape(cells * bins, width)
    profile = column_cells(bands, min(column_cells_count, width))
    vector = bands.mean(axis=1)
    norm = np.linalg.norm(vector)
    return (vector / norm if norm > 0 else vector), profile
