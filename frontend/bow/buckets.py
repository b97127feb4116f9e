"""Buckets of stored words: append-only unit vectors with their ids, and exact search inside chosen buckets.

Both nearest-word indexes (``word_cells``, ``word_tree``) keep their words in buckets (a cell, a
leaf) and answer a batch of queries by searching a few buckets per query exactly; the search is
grouped by bucket so that each bucket's words meet all the queries that chose it in one matrix
product.
"""

from __future__ import annotations

import numpy as np

__all__ = ["Bucket", "best_in_buckets"]


class Bucket:
    """Row-appendable float32 vectors (``vectors[:count]``, shape (count, dim)) and int64 ids.

    The capacity doubles when full, so appending is amortised O(1) per row.
    """

    def __init__(self, dim: int) -> None:
        self.vectors = np.empty((16, dim), dtype=np.float32)
        self.ids = np.empty(16, dtype=np.int64)
        self.count = 0

    def extend(self, vectors: np.ndarray, ids: np.ndarray) -> None:
        """Append rows ``vectors`` (K, dim) with their ``ids`` (K,)."""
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

    def rows(self) -> tuple[np.ndarray, np.ndarray]:
        """The stored ``(vectors (count, dim), ids (count,))``, views."""
        return self.vectors[: self.count], self.ids[: self.count]


def best_in_buckets(
    queries: np.ndarray, rows: np.ndarray, chosen: np.ndarray, buckets: list[Bucket | None]
) -> tuple[np.ndarray, np.ndarray]:
    """Most similar stored word of each query over the buckets chosen for it.

    Parameters
    ----------
    queries : ndarray, shape (N, dim), float32
        Unit vectors.
    rows, chosen : ndarray, shape (P,), int64
        Pairs (query row, bucket number): query ``rows[p]`` searches bucket ``chosen[p]``; a query
        may choose several buckets, each at most once.
    buckets : list of Bucket
        Indexed by bucket number.

    Returns
    -------
    ids : ndarray, shape (N,), int64
        Id of the best word found, -1 where the chosen buckets held none.
    similarity : ndarray, shape (N,), float32
        Its dot product with the query, -inf where none.
    """
    best = np.full(len(queries), -1, dtype=np.int64)
    sim = np.full(len(queries), -np.inf, dtype=np.float32)
    if not len(chosen):
        return best, sim
    order = np.argsort(chosen, kind="stable")
    rows, chosen = rows[order], chosen[order]
    grouped = queries[rows]  # each bucket's queries are one slice
    pair_id = np.full(len(rows), -1, dtype=np.int64)
    pair_sim = np.full(len(rows), -np.inf, dtype=np.float32)
    span = np.arange(len(rows))
    bounds = np.flatnonzero(np.r_[True, chosen[1:] != chosen[:-1], True]).tolist()
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        bucket = buckets[chosen[a]]
        if bucket.count:  # the loop body is the index's cost floor: few numpy calls
            s = grouped[a:b] @ bucket.vectors[: bucket.count].T
            j = s.argmax(axis=1)
            pair_id[a:b], pair_sim[a:b] = bucket.ids[j], s[span[: b - a], j]
    top = np.lexsort((-pair_sim, rows))  # per query, its best pair first
    first = top[np.r_[True, rows[top][1:] != rows[top][:-1]]]
    best[rows[first]], sim[rows[first]] = pair_id[first], pair_sim[first]
    return best, sim
