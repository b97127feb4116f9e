"""The bag-of-words stack of sphere-tsidf / bovw-tfidf: bearings, codebook, density, index, scores."""

import numpy as np
import pytest

from loopgraph.frontend.bow.bearings import (
    equirectangular_bearings,
    image_bearings,
    pinhole_bearings,
    unified_sphere_bearings,
)
from loopgraph.frontend.bow.codebook import IncrementalCodebook, unit_descriptors
from loopgraph.frontend.bow.density import ring_histograms, tanimoto
from loopgraph.frontend.bow.inverted_index import InvertedIndex
from loopgraph.frontend.bow.scoring import idf_weights, place_scores
from loopgraph.frontend.bow.shortlist import WordShortlist
from loopgraph.frontend.bow.verification import epipolar_inliers, relative_heading
from loopgraph.frontend.bow.word_cells import CellIndex
from loopgraph.frontend.bow.word_tree import WordTree


def test_equirectangular_pixel_centres():
    w, h = 512, 128
    b = equirectangular_bearings([[0, h / 2 - 0.5], [w / 4, h / 2 - 0.5], [w / 2, h / 2 - 0.5], [0, 0]], w, h)
    np.testing.assert_allclose(b[0], [1, 0, 0], atol=1e-12)  # column 0 looks forward
    np.testing.assert_allclose(b[1], [0, -1, 0], atol=1e-12)  # a quarter turn clockwise: right
    np.testing.assert_allclose(b[2], [-1, 0, 0], atol=1e-12)
    # top row centre: elevation (H/2 - 1/2) * 2 pi / W, 44.6 deg for the synthetic world's panoramas
    assert np.degrees(np.arcsin(b[3, 2])) == pytest.approx(63.5 * 360 / 512)


def test_pinhole_field_of_view():
    w, h = 240, 192
    b = pinhole_bearings([[(w - 1) / 2, (h - 1) / 2], [(w - 1) / 2 + w / 2, (h - 1) / 2]], w, h, 60.0)
    np.testing.assert_allclose(b[0], [1, 0, 0], atol=1e-12)
    assert np.degrees(np.arctan2(b[1, 1], b[1, 0])) == pytest.approx(-30.0)  # right edge: half the fov
    with pytest.raises(ValueError, match="fov_deg"):
        pinhole_bearings([[0, 0]], w, h, 180.0)


def test_unified_sphere_with_zero_xi_is_a_pinhole_looking_up():
    b = unified_sphere_bearings([[100, 100], [150, 100]], 0.0, 50.0, 50.0, 100.0, 100.0)
    np.testing.assert_allclose(b[0], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(b[1], np.array([0, -1, 1]) / np.sqrt(2), atol=1e-12)  # image x -> body -y
    with pytest.raises(ValueError, match="calibration"):
        image_bearings(np.zeros((1, 2)), (10, 10), "catadioptric", 60.0)


def test_ring_histograms_count_the_other_features_per_ring():
    b = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [np.cos(0.05), np.sin(0.05), 0]])
    hist = ring_histograms(b, 24)
    assert hist.shape == (4, 24) and np.all(hist.sum(axis=1) == 3)
    assert hist[0, 23] == 1 and hist[0, 12] == 1 and hist[0, 0] == 1  # 180, 90 and 2.9 deg away


def test_tanimoto():
    a = np.array([[1.0, 2, 3], [1, 0, 0], [0, 0, 0]])
    b = np.array([[1.0, 2, 3], [0, 1, 0], [0, 0, 0]])
    np.testing.assert_allclose(tanimoto(a, b), [1.0, 0.0, 1.0])
    assert tanimoto(np.array([[2.0, 0]]), np.array([[1.0, 0]]))[0] == pytest.approx(2 / (4 + 1 - 2))


def _near(rng, base, distance):
    """Unit vectors at exactly ``distance`` from the unit rows of ``base``."""
    noise = rng.normal(size=base.shape)
    noise -= (noise * base).sum(1, keepdims=True) * base
    noise /= np.linalg.norm(noise, axis=1, keepdims=True)
    angle = 2 * np.arcsin(distance / 2)
    return np.cos(angle) * base + np.sin(angle) * noise


@pytest.mark.parametrize(
    "index", [WordTree(branching=4, leaf_size=16), CellIndex(cells=4, probes=2, train_size=64)]
)
def test_codebook_radius_and_new_words(index):
    rng = np.random.default_rng(0)
    base = unit_descriptors(rng.random((5, 128)))
    book = IncrementalCodebook(0.22, index)
    words, new = book.quantise(512 * base)  # the OpenCV scale: compared at unit norm
    assert list(words) == [0, 1, 2, 3, 4] and new.all()
    words, new = book.quantise(np.vstack([_near(rng, base[:2], 0.21), _near(rng, base[2:3], 0.23)]))
    assert list(words[:2]) == [0, 1] and not new[:2].any() and new[2] and words[2] == 5
    assert len(book) == 6


def _clustered_words(rng, clusters=20, per=50):
    """Unit vectors in ``clusters`` tight groups, like SIFT words, shape (clusters * per, 128)."""
    centres = unit_descriptors(rng.random((clusters, 128)) ** 4)
    return unit_descriptors(np.repeat(centres, per, axis=0) + 0.3 * rng.random((clusters * per, 128)) ** 4)


def _exact_agreement(index, words, rng):
    index.add(words, np.arange(len(words)))
    queries = unit_descriptors(_near(rng, words[::7], 0.1))
    got, sim, _ = index.search(queries)
    exact = np.argmax(queries @ words.T, axis=1)
    return np.mean(got == exact), sim[got == exact], queries[got == exact], words[got[got == exact]]


def test_cells_agree_with_exact_search():
    rng = np.random.default_rng(1)
    index = CellIndex(cells=16, probes=4, train_size=256)
    agree, sim, q, w = _exact_agreement(index, _clustered_words(rng), rng)
    assert index.centres is not None  # the inverted file is in use
    assert agree >= 0.95
    np.testing.assert_allclose(sim, (q * w).sum(axis=1), rtol=1e-5)  # the reported similarity is the word's


def test_tree_splits_full_leaves_and_keeps_every_word():
    rng = np.random.default_rng(2)
    tree = WordTree(branching=4, leaf_size=32, beam=2, spill=1, seed=0)
    words = _clustered_words(rng)
    for start in range(0, len(words), 100):  # frame-sized batches
        tree.add(words[start : start + 100], np.arange(start, min(start + 100, len(words))))
    leaves = [b for b in tree.buckets if b is not None]
    stored = np.concatenate([b.rows()[1] for b in leaves])
    assert sorted(stored.tolist()) == list(range(len(words)))  # spill 1: each word exactly once
    assert all(b.count <= 32 for b in leaves) and tree.depth >= 2
    internal = np.flatnonzero(tree.children[: tree._nodes, 0] >= 0)
    assert all(tree.buckets[n] is None for n in internal)
    np.testing.assert_allclose(np.linalg.norm(tree.centres[1 : tree._nodes], axis=1), 1.0, rtol=1e-5)


def test_tree_spills_each_word_into_two_leaves():
    rng = np.random.default_rng(3)
    tree = WordTree(branching=4, leaf_size=32, beam=2, spill=2, seed=0)
    words = _clustered_words(rng, clusters=10)
    tree.add(words[:250], np.arange(250))
    tree.add(words[250:], np.arange(250, 500))
    stored = np.concatenate([b.rows()[1] for b in tree.buckets if b is not None])
    copies = np.bincount(stored, minlength=500)
    assert tree.depth >= 1
    assert np.all(copies[:250] == 1)  # added while the root was the only leaf: one place to go
    assert np.all(copies[250:] == 2)


def test_tree_finds_exact_neighbours():
    rng = np.random.default_rng(4)
    tree = WordTree(branching=4, leaf_size=64, beam=4, spill=2, seed=0)
    agree, sim, q, w = _exact_agreement(tree, _clustered_words(rng), rng)
    assert tree.depth >= 2 and agree >= 0.95
    np.testing.assert_allclose(sim, (q * w).sum(axis=1), rtol=1e-5)
    one_leaf = WordTree(leaf_size=4096)  # a single leaf: exact search
    assert _exact_agreement(one_leaf, _clustered_words(rng), rng)[0] == 1.0


def test_tree_is_deterministic_given_its_seed():
    words = _clustered_words(np.random.default_rng(5))
    queries = unit_descriptors(_near(np.random.default_rng(6), words[::5], 0.2))

    def answers(seed):
        tree = WordTree(branching=4, leaf_size=32, beam=2, seed=seed)
        tree.add(words, np.arange(len(words)))
        return tree.search(queries)[0], tree.centres[: tree._nodes].copy()

    (a, ca), (b, cb), (_, cc) = answers(0), answers(0), answers(1)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ca, cb)
    assert ca.shape != cc.shape or not np.array_equal(ca, cc)  # the seed does drive the splits


def test_tree_leaves_identical_words_unsplit():
    tree = WordTree(branching=4, leaf_size=8, spill=1)
    same = unit_descriptors(np.ones((40, 128)))
    tree.add(same, np.arange(40))  # no split can separate them: the leaf's limit grows instead
    assert tree.depth == 0 and tree.buckets[0].count == 40
    with pytest.raises(ValueError, match="branching"):
        WordTree(branching=1)


def _index_with(places_words):
    index = InvertedIndex(bins=3)
    for words in places_words:
        n = len(words)
        index.add_place(np.array(words), np.ones((n, 3)), np.tile([1.0, 0, 0], (n, 1)))
    return index


def test_tfidf_of_a_word_seen_everywhere_is_zero():
    index = _index_with([[0, 1], [0, 2], [0, 3, 3]])
    query = np.array([0, 3])
    idf = idf_weights(index.document_frequency, index.places)
    assert idf[0] == 0.0 and idf[3] == pytest.approx(np.log(3))
    sizes = np.array(index.place_sizes)
    df = index.document_frequency
    scores = place_scores("tfidf", index.postings(query), np.ones((2, 3)), df, sizes, 3)
    np.testing.assert_allclose(scores, [0.0, 0.0, (2 / 3) * np.log(3)])  # n_wi / n_i = 2 / 3


def test_tsidf_weighs_idf_by_density_similarity():
    index = _index_with([[5, 6], [7]])
    df = index.document_frequency
    hist = np.array([[1.0, 1, 1], [2.0, 0, 0]])  # word 5: same histogram; word 6: Tanimoto 2 / (3 + 4 - 2)
    postings = index.postings(np.array([5, 6]))
    ts = place_scores("tsidf", postings, hist, df, np.array(index.place_sizes), 2)
    np.testing.assert_allclose(ts, [np.log(2) * (1 + 2 / 5), 0.0])
    only = place_scores("idf", postings, hist, df, np.array(index.place_sizes), 2)
    np.testing.assert_allclose(only, [2 * np.log(2), 0.0])


def _scene(rng, n):
    """Bearings of n points 3-10 m away seen from the origin and from a pose moved and turned."""
    points = rng.normal(size=(n, 3)) * [6, 6, 1]
    points *= (3 + 7 * rng.random((n, 1))) / np.linalg.norm(points, axis=1, keepdims=True)
    theta, t = 0.6, np.array([0.8, -0.5, 0.0])
    R = np.array([[np.cos(theta), -np.sin(theta), 0], [np.sin(theta), np.cos(theta), 0], [0, 0, 1]])
    bm = points / np.linalg.norm(points, axis=1, keepdims=True)
    local = (points - t) @ R  # R^T (p - t): the points in the query body
    bq = local / np.linalg.norm(local, axis=1, keepdims=True)
    return bq, bm, theta


def test_epipolar_ransac_separates_wrong_matches():
    rng = np.random.default_rng(2)
    bq, bm, _ = _scene(rng, 60)
    wrong = rng.permutation(60)[:20]
    bq[wrong] = bq[rng.permutation(wrong)]  # 20 shuffled pairs
    mask = epipolar_inliers(bq, bm, 1.0, 100, seed=0)
    truth = np.ones(60, bool)
    truth[wrong] = False
    assert mask[truth].mean() >= 0.95 and mask[~truth].mean() <= 0.1
    assert not epipolar_inliers(bq[:8], bm[:8], 1.0, 10, seed=0).any()


def test_relative_heading_from_far_bearings():
    rng = np.random.default_rng(3)
    bm = rng.normal(size=(40, 3))
    bm /= np.linalg.norm(bm, axis=1, keepdims=True)
    theta = -2.5
    R = np.array([[np.cos(theta), -np.sin(theta), 0], [np.sin(theta), np.cos(theta), 0], [0, 0, 1]])
    bq = bm @ R  # far points: rotation only
    bq[:10] = rng.normal(size=(10, 3))  # a quarter of wrong pairs
    assert relative_heading(bq, bm) == pytest.approx(theta, abs=1e-9)
    assert relative_heading(np.zeros((0, 3)), np.zeros((0, 3))) == 0.0


def _place_descriptors(rng: np.random.Generator, places: int, features: int) -> list[np.ndarray]:
    """Distinct random unit descriptors per place, shape (features, 128) each."""
    return [unit_descriptors(rng.random((features, 128)) - 0.5) for _ in range(places)]


def test_word_shortlist_ranks_the_frame_that_shares_the_query_features_first():
    rng = np.random.default_rng(5)
    frames = _place_descriptors(rng, 12, 40)
    shortlist = WordShortlist(0.22, WordTree(128, 8, 256, 4, 3, seed=0))
    for k, d in enumerate(frames):
        assert shortlist.rank_and_insert(d, count=3, limit=k).tolist() == list(range(min(k, 3)))
    # a query seeing frame 7's features again (slightly moved, well inside the word radius) and
    # half of frame 2's: frame 7 first, then frame 2
    noise = 0.003 * (rng.random((40, 128)) - 0.5)
    query = np.vstack([frames[7] + noise, frames[2][:20] + noise[:20]])
    assert shortlist.rank_and_insert(query, count=2, limit=12).tolist() == [2, 7]
    assert len(shortlist) == 13
    # frames at or after `limit` are never returned: with frame 7 excluded, 2 is the best, then
    # the unrelated frames in order (ties at 0 by frame number)
    again = np.vstack([frames[7] + noise, frames[2][:20] + noise[:20]])
    assert shortlist.rank_and_insert(again, count=3, limit=7).tolist() == [0, 1, 2]
    assert shortlist.rank_and_insert(again, count=1, limit=7).tolist() == [2]


def test_word_shortlist_takes_a_frame_without_features():
    shortlist = WordShortlist(0.22, WordTree(128, 8, 256, 4, 3, seed=0))
    assert shortlist.rank_and_insert(np.zeros((0, 128), np.float32), count=2, limit=0).tolist() == []
    d = _place_descriptors(np.random.default_rng(1), 1, 10)[0]
    assert shortlist.rank_and_insert(d, count=2, limit=1).tolist() == [0]
    assert shortlist.rank_and_insert(np.zeros((0, 128), np.float32), count=1, limit=2).tolist() == [0]
