"""Place scores from the postings of a query's words: tf-idf, ts-idf and idf alone.

- ``tfidf`` (Angeli et al. 2008; seed 002 eq. 3): ``sum_w (n_wi / n_i) log(N / n_w)`` over the
  distinct words ``w`` of the query seen in place ``i`` (``n_wi`` occurrences of ``w`` in ``i``,
  ``n_i`` features of ``i``, ``N`` places, ``n_w`` places holding ``w``).
- ``tsidf`` (seed 002 eqs. 4-6): ``sum_w ts_wi log(N / n_w)``, ``ts_wi`` the Tanimoto coefficient
  of the density histograms of ``w`` in the query and in ``i``; when a word occurs more than once
  on either side, its best-matching pair counts (once per word and place).
- ``idf`` (the paper's "SIFT only, no density descriptor"): ``ts_wi = 1``.
"""

from __future__ import annotations

import numpy as np

from loopgraph.frontend.bow.density import tanimoto
from loopgraph.frontend.bow.inverted_index import Postings

__all__ = ["SCORINGS", "idf_weights", "place_scores"]

SCORINGS = ("tsidf", "tfidf", "idf")


def idf_weights(document_frequency: np.ndarray, places: int) -> np.ndarray:
    """``log(N / n_w)`` per word, shape like ``document_frequency``; 0 where ``n_w`` is 0."""
    df = np.asarray(document_frequency, dtype=np.float64)
    return np.where(df > 0, np.log(max(places, 1) / np.maximum(df, 1.0)), 0.0)


def _best_per_word_place(word: np.ndarray, place: np.ndarray, value: np.ndarray):
    """Max of ``value`` per distinct ``(word, place)``: ``(word, place, value)`` of the groups."""
    order = np.lexsort((-value, place, word))
    w, p, v = word[order], place[order], value[order]
    first = np.r_[True, (w[1:] != w[:-1]) | (p[1:] != p[:-1])] if len(w) else np.zeros(0, bool)
    return w[first], p[first], v[first]


def place_scores(
    scoring: str, postings: Postings, query_histograms: np.ndarray, document_frequency: np.ndarray,
    place_sizes: np.ndarray, places: int,
) -> np.ndarray:
    """Score of every stored place for one query, shape (places,), >= 0.

    Parameters
    ----------
    scoring : str
        One of ``SCORINGS``.
    postings : Postings
        The stored postings of the query's words.
    query_histograms : ndarray, shape (N, B)
        Density histograms of the query's features.
    document_frequency : ndarray, shape (words,)
        Places holding each word (``n_w``); the idf is computed for the query's words only.
    place_sizes : ndarray, shape (places,)
        Features per place (``n_i``).
    places : int
    """
    if scoring not in SCORINGS:
        raise ValueError(f"unknown scoring {scoring!r}; one of {SCORINGS}")
    scores = np.zeros(places)
    if not len(postings):
        return scores
    if scoring == "tfidf":
        # One query feature per word (its stored postings repeat for each query duplicate), then
        # n_wi is the number of postings of w in place i.
        words, inverse = np.unique(postings.word, return_inverse=True)
        first = np.full(len(words), np.iinfo(np.int64).max)
        np.minimum.at(first, inverse, postings.feature)
        keep = postings.feature == first[inverse]
        keys, n_wi = np.unique(postings.word[keep] * places + postings.place[keep], return_counts=True)
        w, p = keys // places, keys % places
        tf = n_wi / np.asarray(place_sizes, dtype=np.float64)[p]
        np.add.at(scores, p, tf * idf_weights(document_frequency[w], places))
        return scores
    if scoring == "tsidf":
        ts = tanimoto(query_histograms[postings.feature], postings.histograms)
    else:
        ts = np.ones(len(postings))
    w, p, v = _best_per_word_place(postings.word, postings.place, ts)
    np.add.at(scores, p, v * idf_weights(document_frequency[w], places))
    return scores
