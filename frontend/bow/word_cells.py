"""Nearest-word index by an inverted file: fixed coarse cells, a query searches its nearest few.

Until ``train_size`` words exist, an exact search over all words (one bucket). Then ``cells``
coarse centres are fitted once by seeded spherical k-means on the words so far, every word joins
the cell of its nearest centre, and a query searches the words of its ``probes`` nearest cells
exactly. A query touches about ``probes / cells`` of the words, so its cost is proportional to the
codebook's size W (Lip6 Outdoor: 28.9 -> 83.8 ms per frame from the first to the last 10 % of
frames, ``docs/benchmarks/sphere_tsidf.md``); ``word_tree`` is the index whose cost grows with
log W.
"""

from __future__ import annotations

import numpy as np

from loopgraph.frontend.bow.buckets import Bucket, best_in_buckets
from loopgraph.frontend.bow.kmeans import spherical_kmeans

__all__ = ["CellIndex"]


class CellIndex:
    """Inverted-file nearest-word index; see the module docstring.

    Parameters
    ----------
    dim : int
        Vector length (128 for SIFT).
    cells, probes : int
        Coarse cells and how many a query searches.
    train_size : int
        Words after which the cells are fitted (exact search before).
    seed : int
        Seed of the k-means initialisation.
    """

    def __init__(self, dim: int = 128, cells: int = 1024, probes: int = 4, train_size: int = 8192,
                 seed: int = 0) -> None:  # fmt: skip
        if cells < 1 or not 1 <= probes <= cells or train_size < cells:
            raise ValueError("CellIndex needs 1 <= probes <= cells <= train_size")
        self.dim, self.cells, self.probes, self.train_size, self.seed = dim, cells, probes, train_size, seed
        self.centres: np.ndarray | None = None  # (cells, dim) once fitted
        self.buckets: list[Bucket] = [Bucket(dim)]  # one bucket of all words until then

    def search(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Best stored word of each unit query (N, dim) and where the query would be stored.

        Returns ``ids (N,) int64`` (-1 where none), ``similarity (N,) float32`` (-inf where none)
        and ``places (N, 1) int64``, the nearest cell (0 before the cells exist): ``add``'s ``places``.
        """
        n = len(queries)
        if self.centres is None or not n:
            ids, sim = best_in_buckets(queries, np.arange(n), np.zeros(n, np.int64), self.buckets[:1])
            return ids, sim, np.zeros((n, 1), np.int64)
        coarse = queries @ self.centres.T  # (N, cells)
        probe = np.argpartition(-coarse, self.probes - 1, axis=1)[:, : self.probes]
        ids, sim = best_in_buckets(queries, np.repeat(np.arange(n), self.probes), probe.ravel(), self.buckets)
        return ids, sim, np.argmax(coarse, axis=1)[:, None]

    def add(self, vectors: np.ndarray, ids: np.ndarray, places: np.ndarray | None = None) -> None:
        """Store unit ``vectors`` (K, dim) under ``ids`` (K,), each in the cell of its nearest centre.

        ``places`` (K, 1): those cells, as ``search`` returned them for these vectors (by default
        computed here); ignored before the cells exist.
        """
        if self.centres is None:
            self.buckets[0].extend(vectors, ids)
            if self.buckets[0].count >= self.train_size:
                self._fit_cells()
            return
        cell = np.argmax(vectors @ self.centres.T, axis=1) if places is None else places[:, 0]
        for c in np.unique(cell):
            self.buckets[c].extend(vectors[cell == c], ids[cell == c])

    def _fit_cells(self) -> None:
        words, ids = self.buckets[0].rows()
        self.centres, label = spherical_kmeans(words, self.cells, np.random.default_rng(self.seed))
        self.buckets = [Bucket(self.dim) for _ in range(self.cells)]
        for c in np.unique(label):
            self.buckets[c].extend(words[label == c], ids[label == c])
