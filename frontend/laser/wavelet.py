"""The 3-level db1 (Haar) wavelet compression used to segment scans into submaps (paper section 3)."""

from __future__ import annotations

import numpy as np

__all__ = ["haar_approximation", "scan_dissimilarity"]

_SQRT2 = np.sqrt(2.0)


def haar_approximation(signal: np.ndarray, levels: int = 3) -> np.ndarray:
    """Approximation coefficients of a ``levels``-level db1 (Haar) wavelet transform.

    Each level keeps ``(x[2k] + x[2k+1]) / sqrt(2)``; an odd-length signal is first extended by
    repeating its last sample, as PyWavelets' default ``symmetric`` mode does for db1, so 361
    beams give 181, 91 and 46 coefficients (about 1/8 of the input after 3 levels, as the paper's
    Fig. 4). The high-frequency detail coefficients are dropped.

    Parameters
    ----------
    signal : ndarray, shape (B,) or (N, B)
        Ranges of one scan or of N scans [m].
    levels : int
        Number of levels (paper: 3).

    Returns
    -------
    ndarray, shape (ceil(B / 2**levels),) or (N, ceil(B / 2**levels))
        Approximation coefficients [m * 2**(levels/2)].
    """
    if levels < 0:
        raise ValueError(f"levels must be >= 0, got {levels}")
    x = np.asarray(signal, dtype=np.float64)
    if x.ndim not in (1, 2) or x.shape[-1] < 1:
        raise ValueError(f"signal must have shape (B,) or (N, B) with B >= 1, got {x.shape}")
    for _ in range(levels):
        if x.shape[-1] % 2:
            x = np.concatenate([x, x[..., -1:]], axis=-1)
        x = (x[..., 0::2] + x[..., 1::2]) / _SQRT2
    return x


def scan_dissimilarity(a: np.ndarray, b: np.ndarray) -> float:
    """Euclidean distance between two compressed scans (the paper's segmentation test), shape (K,)."""
    return float(np.linalg.norm(np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)))
