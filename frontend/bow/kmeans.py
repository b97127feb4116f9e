"""Seeded spherical k-means: the partition both nearest-word indexes build their buckets from."""

from __future__ import annotations

import numpy as np

__all__ = ["spherical_kmeans"]


def spherical_kmeans(
    vectors: np.ndarray, k: int, rng: np.random.Generator, iterations: int = 6
) -> tuple[np.ndarray, np.ndarray]:
    """Cluster unit vectors by cosine similarity (Lloyd's iterations from ``k`` distinct seed rows).

    Parameters
    ----------
    vectors : ndarray, shape (N, dim), float32
        Unit vectors, ``N >= k``.
    k : int
        Clusters.
    rng : numpy.random.Generator
        Draws the seed rows (the result is deterministic given its state).
    iterations : int
        Assignment / update rounds (few: the centres only need to split the data, not converge).

    Returns
    -------
    centres : ndarray, shape (k, dim), float32
        Unit centres (a centre that lost all its vectors keeps its previous position).
    labels : ndarray, shape (N,), int64
        Nearest centre of each vector after the last update.
    """
    centres = vectors[rng.choice(len(vectors), k, replace=False)].copy()
    for _ in range(iterations):
        label = np.argmax(vectors @ centres.T, axis=1)
        order = np.argsort(label, kind="stable")
        used, starts = np.unique(label[order], return_index=True)
        sums = np.add.reduceat(vectors[order], starts, axis=0)
        centres[used] = sums / np.maximum(np.linalg.norm(sums, axis=1, keepdims=True), 1e-12)
    return centres, np.argmax(vectors @ centres.T, axis=1)
