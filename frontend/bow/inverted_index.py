"""Inverted index: each visual word -> the places it was seen in, with its density histogram there.

One posting per feature occurrence ``(word, place, histogram)``; a place keeps its features'
words and bearings (for verification). Postings live in growing arrays; a word's postings are
found through a per-word list of posting rows, so a query touches only the postings of its own
words, whatever the size of the map.
"""

from __future__ import annotations

import numpy as np

__all__ = ["InvertedIndex", "Postings"]


class Postings:
    """The postings of a query's words: parallel arrays, shape (K,) each (``histograms`` (K, B)).

    Attributes
    ----------
    feature : ndarray, int64
        Row of the query feature whose word it is.
    word, place : ndarray, int64
    histograms : ndarray, float64
        The stored feature's density histogram.
    """

    def __init__(self, feature, word, place, histograms) -> None:
        self.feature, self.word, self.place, self.histograms = feature, word, place, histograms

    def __len__(self) -> int:
        return len(self.feature)


class InvertedIndex:
    """Postings, document frequencies and per-place features; see the module docstring.

    Parameters
    ----------
    bins : int
        Length of the density histograms.
    """

    def __init__(self, bins: int) -> None:
        self.bins = bins
        self._rows: list[list[int]] = []  # word -> posting rows
        self._place = np.empty(0, dtype=np.int64)
        self._hist = np.empty((0, bins), dtype=np.float32)
        self._count = 0
        self.document_frequency = np.empty(0, dtype=np.int64)  # (words,), places holding the word
        self.place_sizes: list[int] = []  # features per place
        self.place_words: list[np.ndarray] = []
        self.place_bearings: list[np.ndarray] = []

    @property
    def places(self) -> int:
        """Number of places inserted."""
        return len(self.place_sizes)

    def postings(self, words: np.ndarray) -> Postings:
        """Every stored posting of each query word (query features without postings give none)."""
        words = np.asarray(words, dtype=np.int64)
        feature, rows = [], []
        known = len(self._rows)
        for f, w in enumerate(words.tolist()):
            if w < known and self._rows[w]:
                r = self._rows[w]
                rows.extend(r)
                feature.extend([f] * len(r))
        rows_a = np.asarray(rows, dtype=np.int64)
        feature_a = np.asarray(feature, dtype=np.int64)
        histograms = self._hist[rows_a].astype(np.float64)
        return Postings(feature_a, words[feature_a], self._place[rows_a], histograms)

    def add_place(self, words: np.ndarray, histograms: np.ndarray, bearings: np.ndarray) -> int:
        """Insert a place's features; returns its place number (0, 1, ...).

        Parameters
        ----------
        words : ndarray, shape (N,), int64
        histograms : ndarray, shape (N, bins)
        bearings : ndarray, shape (N, 3)
        """
        words = np.asarray(words, dtype=np.int64)
        place = self.places
        n = len(words)
        top = int(words.max()) + 1 if n else 0
        while len(self._rows) < top:
            self._rows.append([])
        if top > len(self.document_frequency):
            self.document_frequency = np.concatenate(
                [self.document_frequency, np.zeros(max(top, 2 * len(self.document_frequency))
                                                   - len(self.document_frequency), np.int64)]
            )
        if self._count + n > len(self._place):
            capacity = max(2 * len(self._place), self._count + n, 1024)
            spare = np.empty(capacity - self._count, np.int64)
            self._place = np.concatenate([self._place[: self._count], spare])
            grown = np.empty((capacity, self.bins), dtype=np.float32)
            grown[: self._count] = self._hist[: self._count]
            self._hist = grown
        rows = self._count + np.arange(n)
        self._place[rows] = place
        self._hist[rows] = histograms
        for w, r in zip(words.tolist(), rows.tolist(), strict=True):
            self._rows[w].append(r)
        self.document_frequency[np.unique(words)] += 1
        self._count += n
        self.place_sizes.append(n)
        self.place_words.append(words)
        self.place_bearings.append(np.asarray(bearings, dtype=np.float64))
        return place
