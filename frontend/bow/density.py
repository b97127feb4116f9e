"""Feature-density histograms on the sphere and their Tanimoto similarity (seed 002, sec. 2.2, eq. 4).

Around each feature the sphere is cut into ``bins`` concentric rings of equal angular width
``180 / bins`` degrees (24 bins: 7.5 deg, the paper's "about 8 deg"); the histogram counts the
place's other features per ring. Descriptors are ignored: it is the structure of the place.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ring_histograms", "tanimoto"]


def ring_histograms(bearings: np.ndarray, bins: int) -> np.ndarray:
    """Ring histogram of every feature of a place, shape (N, bins), float64 counts.

    Parameters
    ----------
    bearings : ndarray, shape (N, 3)
        Unit bearing vectors of the place's features.
    bins : int
        Number of rings covering 0..180 deg around each feature.
    """
    b = np.asarray(bearings, dtype=np.float64).reshape(-1, 3)
    n = len(b)
    if bins < 1:
        raise ValueError(f"bins must be >= 1, got {bins}")
    if n == 0:
        return np.zeros((0, bins))
    angle = np.arccos(np.clip(b @ b.T, -1.0, 1.0))  # (N, N) [rad]
    ring = np.minimum((angle * (bins / np.pi)).astype(np.int64), bins - 1)
    ring[np.arange(n), np.arange(n)] = bins  # the feature itself counts in no ring
    rows = np.repeat(np.arange(n), n)
    flat = np.bincount(rows * (bins + 1) + ring.ravel(), minlength=n * (bins + 1))
    return flat.reshape(n, bins + 1)[:, :bins].astype(np.float64)


def tanimoto(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise Tanimoto coefficient ``<a, b> / (|a|^2 + |b|^2 - <a, b>)``, shape (K,), in [0, 1].

    Two empty histograms are identical: 1.

    Parameters
    ----------
    a, b : ndarray, shape (K, B), non-negative
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    dot = np.einsum("ij,ij->i", a, b)
    denom = np.einsum("ij,ij->i", a, a) + np.einsum("ij,ij->i", b, b) - dot
    return np.where(denom > 0, dot / np.where(denom > 0, denom, 1.0), 1.0)
