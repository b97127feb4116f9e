"""Gaussian submap models in the map space and the observation likelihood (section 4.3, eqs. 5-9)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = [
    "SubmapSums",
    "add_frames",
    "log_observation_likelihood",
    "observation_likelihood",
    "submap_models",
    "submap_models_of",
    "submap_sums",
]


class SubmapSums(NamedTuple):
    """Per submap: frames ``counts`` (m,), summed eigenframes ``sums`` (m, K) and summed squared
    norms ``squares`` (m,), each summed in frame order."""

    counts: np.ndarray
    sums: np.ndarray
    squares: np.ndarray


def submap_sums(eigenframes: np.ndarray, labels: np.ndarray, submaps: int) -> SubmapSums:
    """``SubmapSums`` of the frames ``eigenframes`` (N, K) with submap ids ``labels`` (N,), in
    ``[0, submaps)``."""
    W = np.asarray(eigenframes, dtype=np.float64)
    labels = np.asarray(labels, dtype=np.intp)
    if W.ndim != 2 or labels.shape != (len(W),):
        raise ValueError(f"eigenframes (N, K) and labels (N,) expected, got {W.shape} and {labels.shape}")
    counts = np.bincount(labels, minlength=submaps)[:submaps]
    # per axis, the frames' coordinates summed in frame order (what np.add.at does, 2-3x faster)
    sums = np.zeros((submaps, W.shape[1]))
    for axis in range(W.shape[1]):
        sums[:, axis] = np.bincount(labels, weights=W[:, axis], minlength=submaps)[:submaps]
    squares = np.bincount(labels, weights=np.einsum("ij,ij->i", W, W), minlength=submaps)[:submaps]
    return SubmapSums(counts, sums, squares)


def add_frames(totals: SubmapSums, eigenframes: np.ndarray, labels: np.ndarray, submaps: int) -> SubmapSums:
    """``totals`` with more frames added one by one, in order: bit for bit the ``submap_sums`` of
    all frames (the same additions in the same order), at O(new frames) instead of O(all).

    Parameters
    ----------
    totals : SubmapSums
        Of the earlier frames, over at most ``submaps`` submaps.
    eigenframes : ndarray, shape (n, K)
    labels : ndarray, shape (n,), int
        Submap ids of the new frames, in ``[0, submaps)``.
    """
    W = np.asarray(eigenframes, dtype=np.float64)
    grow = submaps - len(totals.counts)
    counts = np.concatenate([totals.counts, np.zeros(grow, dtype=totals.counts.dtype)])
    sums = np.concatenate([totals.sums, np.zeros((grow, W.shape[1]))])
    squares = np.concatenate([totals.squares, np.zeros(grow)])
    norms = np.einsum("ij,ij->i", W, W)
    for row, label, norm in zip(W, np.asarray(labels, dtype=np.intp).tolist(), norms.tolist(), strict=True):
        counts[label] += 1
        sums[label] += row
        squares[label] += norm
    return SubmapSums(counts, sums, squares)


def submap_models(
    eigenframes: np.ndarray, labels: np.ndarray, submaps: int, min_spread: float = 1e-9
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centre and spread of every submap's cluster of eigenframes.

    Centre ``W_i = mean_j W_i^j`` (eq. 6); spread ``sigma_i^2 = 1/(n(i) - 1) sum_j
    ||W_i - W_i^j||^2`` (eq. 7: the trace of the cluster's diagonal covariance), the variance of
    the Gaussian of eq. 8. A submap with a single frame has no spread estimate; it gets the
    median spread of the others.

    Parameters
    ----------
    eigenframes : ndarray, shape (N, K)
        Eigenframes of the frames to model.
    labels : ndarray, shape (N,), int
        Submap id of each frame, in ``[0, submaps)``.
    submaps : int
        Number of submaps ``m``.
    min_spread : float
        Floor of ``sigma_i^2`` (identical frames give 0).

    Returns
    -------
    centres : ndarray, shape (m, K)
    spreads : ndarray, shape (m,)
        ``sigma_i^2``; NaN for a submap without frames.
    counts : ndarray, shape (m,), int
        ``n(i)``.
    """
    return submap_models_of(submap_sums(eigenframes, labels, submaps), min_spread)


def submap_models_of(
    totals: SubmapSums, min_spread: float = 1e-9
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``submap_models`` from the frames' ``SubmapSums``."""
    counts, sums, squares = totals
    with np.errstate(invalid="ignore", divide="ignore"):
        centres = sums / counts[:, None]
        # sum_j ||W_j - c||^2 = sum_j ||W_j||^2 - n ||c||^2
        scatter = squares - counts * np.einsum("ij,ij->i", centres, centres)
        spreads = np.where(counts > 1, np.maximum(scatter, 0.0) / (counts - 1), np.nan)
    single = counts == 1
    if single.any():
        known = spreads[counts > 1]
        spreads[single] = np.median(known) if len(known) else 1.0
    spreads = np.where(counts > 0, np.maximum(spreads, min_spread), np.nan)
    centres[counts == 0] = 0.0
    return centres, spreads, counts


def observation_likelihood(eigenframe: np.ndarray, centres: np.ndarray, spreads: np.ndarray) -> np.ndarray:
    """``p(z_t | Y_i) = exp(-||W_i - W_t||^2 / (2 sigma_i^2))`` for every submap (eq. 9), unnormalised.

    Parameters
    ----------
    eigenframe : ndarray, shape (K,)
        ``W_t`` of the query.
    centres : ndarray, shape (m, K)
    spreads : ndarray, shape (m,)
        ``sigma_i^2`` (NaN gives 0).

    Returns
    -------
    ndarray, shape (m,), in [0, 1]
    """
    d2 = np.sum((np.asarray(centres) - np.asarray(eigenframe)) ** 2, axis=1)
    with np.errstate(invalid="ignore"):
        out = np.exp(-0.5 * d2 / spreads)
    return np.nan_to_num(out, nan=0.0)


def log_observation_likelihood(
    eigenframe: np.ndarray, centres: np.ndarray, spreads: np.ndarray
) -> np.ndarray:
    """``log p(z_t | Y_i)`` of eq. 9, shape (m,); ``-inf`` for a submap without a model.

    The log form keeps the Bayes update exact when every likelihood underflows ``exp``.
    """
    d2 = np.sum((np.asarray(centres) - np.asarray(eigenframe)) ** 2, axis=1)
    with np.errstate(invalid="ignore"):
        out = -0.5 * d2 / spreads
    return np.where(np.isnan(out), -np.inf, out)
