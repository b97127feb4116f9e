"""Incremental visual codebook: words equal within a Euclidean radius, added online.

A descriptor is the word of its nearest stored word when that word lies within ``radius``
(seed 002: 0.22), and otherwise becomes a new word (its own centre; words never move).
Descriptors are compared at unit L2 norm: OpenCV's SIFT descriptors are Lowe's unit vectors
(clipped at 0.2, renormalised) scaled by 512 and rounded to bytes, so their norm is 512 +- 1 and
``descriptor / |descriptor|`` is the scale on which the paper's 0.22 is meaningful. On Lip6
Outdoor (consecutive frames 0-1) the nearest neighbour of a feature lies within 0.22 for 11 % of
features, its median is 0.60 and unrelated pairs lie at about 1.0 (``scripts/bench_codebook.py``):
0.22 is a strict "same physical point" threshold; at the raw 512 scale it would mean identity.

Nearest-word index (the paper: an unbalanced kd-tree; exact kd-trees in 128-D take seconds per
frame at 10^5 words, measured): an inverted-file index built in the codebook itself. Until
``train_size`` words exist, an exact search over all words. Then ``cells`` coarse centres are
fitted once by seeded k-means on the words so far, every word joins the cell of its nearest
centre, and a query searches the words of its ``probes`` nearest cells exactly. The search
touches about ``probes / cells`` of the codebook: its cost grows with the codebook but slowly
(see ``scripts/bench_codebook.py`` for the measured time and agreement with exact search).
"""

from __future__ import annotations

import numpy as np

__all__ = ["IncrementalCodebook", "unit_descriptors"]


def unit_descriptors(descriptors: np.ndarray) -> np.ndarray:
    """Descriptors scaled to unit L2 norm, shape (N, D), float32 (zero rows stay zero)."""
    d = np.asarray(descriptors, dtype=np.float32)
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    return d / np.where(norm > 0, norm, 1.0)


class _Growing:
    """A row-appendable float32 / int64 array pair with doubling capacity."""

    def __init__(self, dim: int) -> None:
        self.vectors = np.empty((16, dim), dtype=np.float32)
        self.ids = np.empty(16, dtype=np.int64)
        self.count = 0

    def extend(self, vectors: np.ndarray, ids: np.ndarray) -> None:
        n, k = self.count, len(ids)
        if n + k > len(self.ids):
            capacity = max(2 * len(self.ids), n + k)
            grown = np.empty((capacity, self.vectors.shape[1]), dtype=np.float32)
            grown[:n] = self.vectors[:n]
            self.vectors = grown
            self.ids = np.concatenate([self.ids[:n], np.empty(capacity - n, dtype=np.int64)])
        self.vectors[n : n + k] = vectors
        self.ids[n : n + k] = ids
        self.count = n + k


class IncrementalCodebook:
    """Online codebook with nearest-word lookup; see the module docstring.

    Parameters
    ----------
    radius : float
        Two unit descriptors closer than this are the same word.
    dim : int
        Descriptor length (128 for SIFT).
    cells, probes : int
        Coarse cells of the index and how many a query searches.
    train_size : int
        Words after which the coarse cells are fitted (exact search before).
    seed : int
        Seed of the k-means initialisation.
    """

    def __init__(
        self, radius: float = 0.22, dim: int = 128, cells: int = 1024, probes: int = 4,
        train_size: int = 8192, seed: int = 0,
    ) -> None:
        if radius <= 0 or cells < 1 or not 1 <= probes <= cells or train_size < cells:
            raise ValueError("codebook needs radius > 0, 1 <= probes <= cells <= train_size")
        self.radius, self.dim, self.cells, self.probes = float(radius), dim, cells, probes
        self.train_size, self.seed = train_size, seed
        self._all = _Growing(dim)  # every word until the cells exist
        self._centres: np.ndarray | None = None
        self._cell: list[_Growing] = []
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def nearest(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest stored word of each unit query, ``(ids (N,) int64, distances (N,))``; -1 / inf if none."""
        q = np.asarray(queries, dtype=np.float32)
        best = np.full(len(q), -1, dtype=np.int64)
        sim = np.full(len(q), -np.inf, dtype=np.float32)
        if self._centres is None:
            if self._all.count and len(q):
                s = q @ self._all.vectors[: self._all.count].T
                j = np.argmax(s, axis=1)
                best, sim = self._all.ids[j], s[np.arange(len(q)), j]
        elif len(q):
            coarse = q @ self._centres.T  # (N, cells)
            probe = np.argpartition(-coarse, self.probes - 1, axis=1)[:, : self.probes].ravel()
            order = np.argsort(probe, kind="stable")
            rows, cells = order // self.probes, probe[order]
            bounds = np.flatnonzero(np.r_[True, cells[1:] != cells[:-1], True])
            hit_rows, hit_ids, hit_sims = [], [], []
            for a, b in zip(bounds[:-1].tolist(), bounds[1:].tolist(), strict=True):
                cell = self._cell[cells[a]]
                if cell.count:
                    r = rows[a:b]
                    s = q[r] @ cell.vectors[: cell.count].T
                    j = s.argmax(axis=1)
                    hit_rows.append(r)
                    hit_ids.append(cell.ids[j])
                    hit_sims.append(s[np.arange(len(r)), j])
            if hit_rows:
                r, ids, sims = np.concatenate(hit_rows), np.concatenate(hit_ids), np.concatenate(hit_sims)
                keep = np.lexsort((-sims, r))  # best per query first
                first = np.r_[True, r[keep][1:] != r[keep][:-1]]
                r, ids, sims = r[keep][first], ids[keep][first], sims[keep][first]
                best[r], sim[r] = ids, sims
        dist = np.sqrt(np.maximum(2.0 - 2.0 * sim.astype(np.float64), 0.0))  # unit vectors
        return best, np.where(best >= 0, dist, np.inf)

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
        words, dist = self.nearest(q)
        new = ~(dist <= self.radius)
        first = self._size
        words[new] = first + np.arange(int(new.sum()))
        self._add(q[new], words[new])
        self._size += int(new.sum())
        return words, new

    def _add(self, vectors: np.ndarray, ids: np.ndarray) -> None:
        if self._centres is None:
            self._all.extend(vectors, ids)
            if self._all.count >= self.train_size:
                self._build_cells()
            return
        cell = np.argmax(vectors @ self._centres.T, axis=1) if len(ids) else np.zeros(0, np.int64)
        for c in np.unique(cell):
            self._cell[c].extend(vectors[cell == c], ids[cell == c])

    def _build_cells(self, iterations: int = 6) -> None:
        """Seeded spherical k-means on the words so far, then every word joins its nearest cell."""
        words = self._all.vectors[: self._all.count]
        ids = self._all.ids[: self._all.count]
        rng = np.random.default_rng(self.seed)
        centres = words[rng.choice(len(words), self.cells, replace=False)].copy()
        for _ in range(iterations):
            label = np.argmax(words @ centres.T, axis=1)
            order = np.argsort(label, kind="stable")
            used, starts = np.unique(label[order], return_index=True)
            centres[used] = unit_descriptors(np.add.reduceat(words[order], starts, axis=0))
        self._centres = centres
        self._cell = [_Growing(self.dim) for _ in range(self.cells)]
        self._all = _Growing(self.dim)
        label = np.argmax(words @ centres.T, axis=1)
        for c in np.unique(label):
            self._cell[c].extend(words[label == c], ids[label == c])
