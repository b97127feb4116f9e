"""Relative heading of two panoramas from the circular shift that best aligns their column profiles.

On an equirectangular panorama a rotation of the robot about its vertical axis shifts every
column circularly (``frontend.descriptors.fourier_signature``: a robot turned by ``dtheta``
counter-clockwise sees at column ``c + dtheta W / 2 pi`` what it saw at ``c``). A descriptor that
keeps, besides its heading-invariant vector, a *profile* per column cell (Gist energies or HOG
histograms of each cell, shape (F, C)) therefore gets the heading by searching the shift ``s``
that maximises the circular cross-correlation ``r(s) = sum_c P_q[:, c + s] . P_m[:, c]``, computed
for all shifts at once with the FFT along the columns and refined by a parabola through the peak.
"""

from __future__ import annotations

import numpy as np

__all__ = ["column_cells", "shift_heading"]


def column_cells(values: np.ndarray, cells: int) -> np.ndarray:
    """Mean of ``values`` over ``cells`` equal groups of columns (last axis), shape (..., cells).

    Parameters
    ----------
    values : ndarray, shape (..., W)
    cells : int
        1 <= cells <= W; W need not be a multiple (groups differ by one column at most).
    """
    width = values.shape[-1]
    if not 1 <= cells <= width:
        raise ValueError(f"column cells must be in [1, {width}], got {cells}")
    edges = np.linspace(0, width, cells + 1).round().astype(int)
    return np.add.reduceat(values, edges[:-1], axis=-1) / np.diff(edges)


def shift_heading(query: np.ndarray, match: np.ndarray) -> tuple[float, float]:
    """Heading of the query view in the match view's frame, from column profiles.

    Parameters
    ----------
    query, match : ndarray, shape (F, C), float
        Per-column-cell features of the two panoramas (same shape), cells spanning 360 degrees.

    Returns
    -------
    dtheta : float
        Relative heading [rad] in [-pi, pi), resolution about ``2 pi / C`` refined to a fraction
        of it by the parabola.
    sharpness : float
        Peak correlation of the mean-removed profiles over the product of their norms, in [0, 1]
        (1: the same profile shifted by a whole number of cells).
    """
    if query.shape != match.shape or query.ndim != 2:
        raise ValueError(f"profiles must be two (F, C) arrays of one shape, got {query.shape}, {match.shape}")
    q = query - query.mean(axis=1, keepdims=True)
    m = match - match.mean(axis=1, keepdims=True)
    cells = q.shape[1]
    corr = np.fft.irfft((np.fft.rfft(q, axis=1) * np.conj(np.fft.rfft(m, axis=1))).sum(axis=0), n=cells)
    peak = int(np.argmax(corr))
    left, centre, right = corr[peak - 1], corr[peak], corr[(peak + 1) % cells]
    denom = left - 2.0 * centre + right
    offset = 0.5 * (left - right) / denom if denom < 0 else 0.0
    dtheta = (peak + offset) * (2.0 * np.pi / cells)
    norm = np.linalg.norm(q) * np.linalg.norm(m)
    sharpness = float(np.clip(centre / norm, 0.0, 1.0)) if norm > 0 else 0.0
    return float((dtheta + np.pi) % (2.0 * np.pi) - np.pi), sharpness
