"""Incremental visual codebook: words equal within a Euclidean radius, added online.

A descriptor is the word of its nearest stored word when that word lies within ``radius``
(seed 002: 0.22), and otherwise becomes a new word (its own centre; words never move).
Descriptors are compared at unit L2 norm: OpenCV's SIFT descriptors are Lowe's unit vectors
(clipped at 0.2, renormalised) scaled by 512 and rounded to bytes, so their norm is 512 +- 1 and
``descriptor / |descriptor|`` is the scale on which the paper's 0.22 is meaningful. On Lip6
Outdoor (consecutive frames 0-1) the nearest neighbour of a feature lies within 0.22 for 11 % of
features, its median is 0.60 and unrelated pairs lie at about 1.0 (``scripts/bench_codebook.py``):
0.22 is a strict "same physical point" threshold; at the raw 512 scale it would mean identity.

Nearest-word index: any object with ``search(unit queries) -> (ids, similarity, places)`` and
``add(unit vectors, ids, places)`` (``places``: where ``search`` would store each query):
``word_tree.WordTree`` (default of ``sphere-tsidf``: a hierarchical k-means tree, query cost
growing with log W) or ``word_cells.CellIndex`` (an inverted file, cost growing with W).
The paper uses an unbalanced kd-tree; exact kd-trees in 128-D take seconds per frame at 10^5 words
(measured, ``docs/benchmarks/sphere_tsidf.md``). Both indexes are approximate: the measured
agreement with the exact nearest word is in the benchmark doc (``scripts/bench_codebook.py``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["IncrementalCodebook", "unit_descriptors"]


def unit_descriptors(descriptors: np.ndarray) -> np.ndarray:
    """Descriptors scaled to unit L2 norm, shape (N, D), float32 (zero rows stay zero)."""
    d = np.asarray(descriptors, dtype=np.float32)
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    return d / np.where(norm > 0, norm, 1.0)


class IncrementalCodebook:
    """Online codebook with nearest-word lookup; see the module docstring.

    Parameters
    ----------
    radius : float
        Two unit descriptors closer than this are the same word.
    index : WordTree or CellIndex
        Empty nearest-word index the codebook fills (its ``dim`` is the descriptor length).
    """

    def __init__(self, radius: float, index) -> None:
        if radius <= 0:
            raise ValueError("codebook needs radius > 0")
        self.radius, self.index, self.dim = float(radius), index, index.dim
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def nearest(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest stored word of each unit query, ``(ids (N,) int64, distances (N,))``; -1 / inf if none."""
        best, dist, _ = self._search(np.asarray(queries, dtype=np.float32))
        return best, dist

    def _search(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        best, sim, places = self.index.search(queries)
        dist = np.sqrt(np.maximum(2.0 - 2.0 * sim.astype(np.float64), 0.0))  # unit vectors
        return best, np.where(best >= 0, dist, np.inf), places

    def quantise(self, descriptors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Word of each descriptor, adding the unmatched ones as new words.

        Parameters
        ----------
        descriptors : ndarray, shape (N, dim)
            Any positive scale: they are compared at unit norm.

        Returns
        -------
        words : ndarray, shape (N,), int64
        new : ndarray, shape (N,), bool
            The descriptor started a new word (features of one frame never merge with each other).
        """
        q = unit_descriptors(np.asarray(descriptors).reshape(-1, self.dim))
        words, dist, places = self._search(q)
        new = ~(dist <= self.radius)
        words[new] = self._size + np.arange(int(new.sum()))
        self.index.add(q[new], words[new], places[new])
        self._size += int(new.sum())
        return words, new
