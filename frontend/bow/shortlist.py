"""The earlier frames most like a query by tf-idf over an incremental SIFT codebook: a shortlist.

A method that compares frames pairwise (``ds-cluster``'s SIFT distance, eq. 4 of seed 000)
measures each query only against the frames this ranks first, instead of against every earlier
frame. The words and the scores are those of ``bovw-tfidf`` (``frontend.bow.codebook``,
``frontend.bow.scoring``: Angeli et al.'s tf-idf), over the descriptors the method has computed
already, so the index costs a codebook lookup per feature and no second feature extraction.
"""

from __future__ import annotations

import numpy as np

from loopgraph.frontend.bow.codebook import IncrementalCodebook
from loopgraph.frontend.bow.inverted_index import InvertedIndex
from loopgraph.frontend.bow.scoring import place_scores

__all__ = ["WordShortlist"]


class WordShortlist:
    """Frames inserted in order (0, 1, ...), ranked for a query by tf-idf.

    Parameters
    ----------
    radius : float
        Codebook word radius at unit descriptor norm (``IncrementalCodebook``).
    index
        An empty nearest-word index (``sphere_tsidf.word_index`` of a config).
    """

    def __init__(self, radius: float, index) -> None:
        self._codebook = IncrementalCodebook(radius, index)
        self._index = InvertedIndex(bins=1)  # tf-idf reads no density histogram

    def __len__(self) -> int:
        return self._index.places

    def rank_and_insert(self, descriptors: np.ndarray, count: int, limit: int) -> np.ndarray:
        """The ``count`` best-scoring of frames ``0 .. limit - 1`` for this query, then insert it.

        Parameters
        ----------
        descriptors : ndarray, shape (N, 128)
            The query frame's SIFT descriptors (any positive scale).
        count : int
            Frames to return; all of ``0 .. limit - 1`` when they are no more than ``count``.
        limit : int
            Only frames inserted before this one are candidates (the others are too recent).

        Returns
        -------
        ndarray, shape (min(count, limit),), int64
            Frame numbers, ascending. Frames that share no word with the query score 0 and come
            last, lowest numbers first.
        """
        limit = min(limit, len(self))
        words, new = self._codebook.quantise(np.asarray(descriptors).reshape(-1, 128))
        if limit <= count:
            chosen = np.arange(limit, dtype=np.int64)
        else:
            index = self._index
            scores = place_scores(
                "tfidf", index.postings(words[~new]), np.zeros((int((~new).sum()), 1)),
                index.document_frequency, np.asarray(index.place_sizes), index.places,
            )[:limit]  # fmt: skip
            order = np.lexsort((np.arange(limit), -scores))  # best first, ties by frame number
            chosen = np.sort(order[:count]).astype(np.int64)
        self._index.add_place(words, np.zeros((len(words), 1)), np.zeros((len(words), 3)))
        return chosen
