"""Nearest-word index by an incremental hierarchical k-means tree: query cost grows with log W.

The words live in the tree's leaves, at most ``leaf_size`` each. A new word descends by a beam
search of width ``spill`` (below) and is appended to each of the ``spill`` leaves reached; a leaf that
outgrows ``leaf_size`` is split by seeded spherical k-means into ``branching`` child leaves and
becomes an internal node whose children's centres are the k-means centres (centres never move
afterwards, like the words). A batch of queries descends together by a beam search: each query
keeps the ``beam`` most similar nodes of the frontier, internal nodes replaced by their children,
until the beam holds leaves only; those ``beam`` leaves are then searched exactly. A query thus
costs about ``beam * branching * depth`` centre products plus ``beam * leaf_size`` word products:
the depth grows with log W, the rest is fixed. Insertion costs ``spill * branching * depth``
products per word plus an occasional split of ``leaf_size`` words.

Why ``spill``: words within the radius 0.22 of a query often lie across a boundary of the
partition at some level (Lip6, 140 k words, beam 4, one copy per word: 16 % of the words within
0.22 are missed, the divergence from the query's path spread over all depths). Over all of Lip6
(370 k words, beam 4, leaves of 256) the word within 0.22 is found for 92.5 % of the features
that have one with 2 copies, 96.7 % with 3 (the default; the inverted file: 97.8 %; same scratch
loop), at 3 x the memory of the vectors; ``scripts/bench_codebook.py`` gives 97.6 % for the tree
and 97.5 % for the inverted file (``docs/benchmarks/sphere_tsidf.md``).

Why not a larger beam instead: the search's cost is ``beam`` leaf scans per query, the insertion's
``spill`` appends per new word, which are cheaper; and the cost per frame stays bounded by
``features x beam`` leaf scans once the tree has more leaves than that (the leaf search is
grouped by leaf, one matrix product per leaf and its queries).

This is the hierarchical k-means tree of Fukunaga & Narendra (1975) / Muja & Lowe's FLANN, made
incremental (leaves split as they fill) and searched by a fixed-width beam (vectorised over a
frame's descriptors) instead of a best-bin-first priority queue; the paper (seed 002) uses an
unbalanced kd-tree, which does not prune in 128-D (``docs/benchmarks/sphere_tsidf.md``).
"""

from __future__ import annotations

import numpy as np

from loopgraph.frontend.bow.buckets import Bucket, best_in_buckets
from loopgraph.frontend.bow.kmeans import spherical_kmeans

__all__ = ["WordTree"]


class WordTree:
    """Incremental hierarchical k-means tree over unit vectors; see the module docstring.

    Parameters
    ----------
    dim : int
        Vector length (128 for SIFT).
    branching : int
        Children of a split leaf (k of the k-means).
    leaf_size : int
        Words a leaf holds before it is split.
    beam : int
        Nodes a query keeps per level, hence leaves it searches.
    spill : int
        Leaves a new word is stored in: its ``spill`` best by the same beam descent (a word near a
        boundary of the partition is found from both sides; memory grows by this factor).
    seed : int
        Seed of the k-means initialisations (the tree is deterministic given it and the input order).
    """

    def __init__(
        self, dim: int = 128, branching: int = 8, leaf_size: int = 256, beam: int = 4, spill: int = 3,
        seed: int = 0,
    ) -> None:  # fmt: skip
        if branching < 2 or leaf_size < branching or beam < 1 or spill < 1:
            raise ValueError("WordTree needs branching >= 2, leaf_size >= branching, beam >= 1, spill >= 1")
        self.dim, self.branching, self.leaf_size = dim, branching, leaf_size
        self.beam, self.spill = beam, spill
        self._rng = np.random.default_rng(seed)
        self.centres = np.zeros((1, dim), dtype=np.float32)  # (nodes, dim); the root's is unused
        self.children = np.full((1, branching), -1, dtype=np.int64)  # (nodes, branching); -1: a leaf
        self.buckets: list[Bucket | None] = [Bucket(dim)]  # a leaf's words; None for internal nodes
        self._limit = [leaf_size]  # per leaf: raised where k-means cannot separate the words
        self._nodes = 1

    @property
    def depth(self) -> int:
        """Levels below the root of the deepest leaf."""
        depth, level = 0, np.array([0])
        while True:
            level = self.children[level].ravel()
            level = level[level >= 0]
            if not len(level):
                return depth
            depth += 1

    def search(self, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Best stored word of each unit query (N, dim) and where the query would be stored.

        Returns
        -------
        ids : ndarray, shape (N,), int64
            -1 where none was found.
        similarity : ndarray, shape (N,), float32
            Dot product with the query, -inf where none.
        places : ndarray, shape (N, min(spill, beam)), int64
            The query's most similar leaves of the beam, -1 padded: ``add``'s ``places``.
        """
        beam, sims = self._descend(queries, self.beam)
        rows, slots = np.nonzero(beam >= 0)
        ids, best = best_in_buckets(queries, rows, beam[rows, slots], self.buckets)
        width = min(self.spill, self.beam)
        top = np.argsort(-sims, axis=1, kind="stable")[:, :width]
        return ids, best, np.take_along_axis(beam, top, axis=1)

    def add(self, vectors: np.ndarray, ids: np.ndarray, places: np.ndarray | None = None) -> None:
        """Store unit ``vectors`` (K, dim) under ``ids`` (K,) in their leaves, splitting the overfull ones.

        ``places`` (K, S): the leaves to store each vector in, as ``search`` returned them for these
        vectors (saves a descent); by default the ``spill`` leaves of a beam descent.
        """
        leaves = self._descend(vectors, self.spill)[0] if places is None else places
        rows, slots = np.nonzero(leaves >= 0)
        leaf = leaves[rows, slots]
        order = np.argsort(leaf, kind="stable")
        leaf, grouped, grouped_ids = leaf[order], vectors[rows[order]], ids[rows[order]]
        bounds = np.flatnonzero(np.r_[True, leaf[1:] != leaf[:-1], True]).tolist() if len(leaf) else [0]
        for start, end in zip(bounds[:-1], bounds[1:], strict=True):
            self.buckets[leaf[start]].extend(grouped[start:end], grouped_ids[start:end])
        for start in bounds[:-1]:
            self._split_if_full(int(leaf[start]))

    def _descend(self, queries: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
        """Beam search from the root: ``(leaves (N, width), similarity (N, width))``, -1 / -inf padded."""
        n, k = len(queries), self.branching
        nodes = np.full((n, width), -1, dtype=np.int64)
        sims = np.full((n, width), -np.inf, dtype=np.float32)
        nodes[:, 0], sims[:, 0] = 0, 0.0
        while True:
            internal = nodes >= 0
            internal[internal] = self.children[nodes[internal], 0] >= 0
            if not internal.any():
                return nodes, sims
            # candidates per beam slot: a leaf (or padding) stays in column 0, an internal node
            # gives way to its k children
            cand = np.full((n, width, k), -1, dtype=np.int64)
            cand_sims = np.full((n, width, k), -np.inf, dtype=np.float32)
            cand[:, :, 0] = np.where(internal, -1, nodes)
            cand_sims[:, :, 0] = np.where(internal, -np.inf, sims)
            r, s = np.nonzero(internal)
            child = self.children[nodes[r, s]]  # (P, k)
            cand[r, s] = child
            cand_sims[r, s] = np.einsum("pd,pkd->pk", queries[r], self.centres[child])
            cand, cand_sims = cand.reshape(n, width * k), cand_sims.reshape(n, width * k)
            if width == 1:
                top = np.argmax(cand_sims, axis=1)[:, None]
            else:
                top = np.argpartition(-cand_sims, width - 1, axis=1)[:, :width]
            nodes = np.take_along_axis(cand, top, axis=1)
            sims = np.take_along_axis(cand_sims, top, axis=1)

    def _split_if_full(self, node: int) -> None:
        """Split leaf ``node`` into ``branching`` leaves while it holds more than its limit."""
        bucket = self.buckets[node]
        if bucket.count <= self._limit[node]:
            return
        vectors, ids = bucket.rows()
        centres, label = spherical_kmeans(vectors, self.branching, self._rng)
        if np.bincount(label, minlength=self.branching).max() == len(ids):
            self._limit[node] *= 2  # (near-)identical words: no split separates them
            return
        first = self._grow(centres)
        self.children[node] = first + np.arange(self.branching)
        self.buckets[node] = None
        for c in range(self.branching):
            self.buckets[first + c].extend(vectors[label == c], ids[label == c])
        for c in range(self.branching):
            self._split_if_full(first + c)

    def _grow(self, centres: np.ndarray) -> int:
        """Append ``len(centres)`` empty leaves with these centres; the first one's node number."""
        first, k = self._nodes, len(centres)
        if first + k > len(self.centres):
            capacity = max(2 * len(self.centres), first + k)
            more = capacity - first
            self.centres = np.concatenate([self.centres[:first], np.zeros((more, self.dim), np.float32)])
            self.children = np.concatenate([self.children[:first], np.full((more, k), -1, np.int64)])
        self.centres[first : first + k] = centres
        self.children[first : first + k] = -1
        self.buckets.extend(Bucket(self.dim) for _ in range(k))
        self._limit.extend([self.leaf_size] * k)
        self._nodes += k
        return first
