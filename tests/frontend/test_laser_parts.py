"""The parts of method laser-bayes: wavelet, segmentation, PCA space, submap models, Markov steps."""

import numpy as np
import pytest

from loopgraph.frontend.laser.markov import (
    Inference,
    combine_levels,
    entropy,
    inference_step,
    mix_uniform,
    node_prediction,
    node_steps,
    normalise,
    shift_prediction,
    submap_update,
)
from loopgraph.frontend.laser.pca_space import ScanScatter, project
from loopgraph.frontend.laser.segmentation import Segmenter, heading_change
from loopgraph.frontend.laser.submap_model import (
    add_frames,
    log_observation_likelihood,
    observation_likelihood,
    submap_models,
    submap_models_of,
    submap_sums,
)
from loopgraph.frontend.laser.wavelet import haar_approximation


def test_haar_lengths_and_values():
    assert haar_approximation(np.ones(361)).shape == (46,)
    assert haar_approximation(np.ones(180)).shape == (23,)
    np.testing.assert_allclose(haar_approximation(np.ones(8)), [8 / np.sqrt(8)])
    x = np.arange(4.0)
    np.testing.assert_allclose(haar_approximation(x, 1), [1 / np.sqrt(2), 5 / np.sqrt(2)])
    batch = np.random.default_rng(0).random((3, 361))
    np.testing.assert_allclose(haar_approximation(batch)[1], haar_approximation(batch[1]))


def test_haar_preserves_energy_of_smooth_signal():
    x = np.full(64, 3.0)  # detail coefficients vanish, so energy is kept
    assert np.isclose(np.sum(haar_approximation(x) ** 2), np.sum(x**2))


def test_heading_change_wraps():
    assert np.isclose(heading_change(np.pi - 0.1, -np.pi + 0.1), 0.2)
    assert np.isclose(heading_change(0.0, np.pi), np.pi)


def test_segmenter_heading_appearance_and_nodes():
    seg = Segmenter(np.pi / 4, 4.0, 3, 1.0)
    rng = np.random.default_rng(0)
    base = rng.random(46)
    steps = [seg.update(base + 0.01 * rng.random(46), 0.0, 0.4) for _ in range(10)]
    assert steps[0].new_submap and steps[0].reason == "first"
    assert {s.submap for s in steps} == {0}
    assert [s.node for s in steps] == [0, 0, 0, 1, 1, 2, 2, 2, 3, 3]  # 1 m nodes at 0.4 m steps
    turned = seg.update(base, 1.0, 0.4)
    assert turned.new_submap and turned.reason == "heading" and turned.submap == 1
    for _ in range(3):
        seg.update(base, 1.0, 0.4)
    jump = seg.update(base + 5.0, 1.0, 0.4)
    assert jump.new_submap and jump.reason == "appearance"


def test_incremental_pca_equals_batch():
    rng = np.random.default_rng(1)
    scans = 10 + rng.normal(size=(200, 30)) @ rng.normal(size=(30, 30))
    acc = ScanScatter(30)
    for s in scans:
        acc.add(s)
    space = acc.space(5)
    np.testing.assert_allclose(space.mean, scans.mean(0))
    centred = scans - scans.mean(0)
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    np.testing.assert_allclose(space.eigenvalues, sv[:5] ** 2 / len(scans), rtol=1e-8)
    np.testing.assert_allclose(np.abs(space.basis.T @ vt[:5].T), np.eye(5), atol=1e-6)
    assert project(scans, space).shape == (200, 5) and 0 < space.explained < 1


def test_submap_models_and_likelihood():
    W = np.array([[0.0, 0.0], [2.0, 0.0], [10.0, 10.0], [10.0, 12.0], [10.0, 14.0]])
    centres, spreads, counts = submap_models(W, np.array([0, 0, 1, 1, 1]), 3)
    np.testing.assert_allclose(centres[:2], [[1, 0], [10, 12]])
    np.testing.assert_allclose(spreads[:2], [2.0, 4.0])  # eq. 7 with n - 1
    assert list(counts) == [2, 3, 0] and np.isnan(spreads[2])
    lik = observation_likelihood(np.array([1.0, 0.0]), centres, spreads)
    assert lik[0] == 1.0 and lik[1] < 1e-10 and lik[2] == 0.0
    np.testing.assert_allclose(
        np.exp(log_observation_likelihood(np.array([1.0, 1.0]), centres, spreads)),
        observation_likelihood(np.array([1.0, 1.0]), centres, spreads),
    )


def test_submap_centres_are_the_frames_summed_in_order_bit_for_bit():
    """The centres equal the sums accumulated frame by frame (np.add.at) over the counts, exactly."""
    rng = np.random.default_rng(3)
    W = rng.normal(size=(500, 40)) * 10
    labels = np.sort(rng.integers(0, 37, 500))
    centres, _, counts = submap_models(W, labels, 40)
    sums = np.zeros((40, 40))
    np.add.at(sums, labels, W)
    used = counts > 0
    assert np.array_equal(centres[used], sums[used] / counts[used, None])
    assert not used.all() and np.all(centres[~used] == 0.0)


def test_submap_sums_grown_frame_by_frame_equal_the_batch_bit_for_bit():
    """What laser-bayes keeps between scans (frames added as they are mapped, 1-3 at a time)
    equals the sums and models of all frames at once, to the last bit."""
    rng = np.random.default_rng(5)
    W = rng.normal(size=(400, 30)) * 10 ** rng.uniform(-2, 2, size=(400, 1))
    labels = np.sort(rng.integers(0, 25, 400))
    totals, done = submap_sums(W[:7], labels[:7], int(labels[6]) + 1), 7
    while done < len(W):
        step = int(rng.integers(1, 4))
        new = slice(done, min(done + step, len(W)))
        totals, done = add_frames(totals, W[new], labels[new], int(labels[new.stop - 1]) + 1), new.stop
    batch = submap_sums(W, labels, int(labels[-1]) + 1)
    for grown, whole in zip(totals, batch, strict=True):
        assert np.array_equal(grown, whole)
    models, reference = submap_models_of(totals), submap_models(W, labels, int(labels[-1]) + 1)
    for grown, whole in zip(models, reference, strict=True):
        assert np.array_equal(grown, whole, equal_nan=True)


def test_shift_model_moves_gamma_forward_and_wraps():
    b = np.array([0.0, 1.0, 0.0])
    np.testing.assert_allclose(shift_prediction(b, 0.7, True), [0, 0.3, 0.7])
    np.testing.assert_allclose(shift_prediction(np.array([0, 0, 1.0]), 0.7, True), [0.7, 0, 0.3])
    np.testing.assert_allclose(shift_prediction(b, 0.7, False), b)
    np.testing.assert_allclose(submap_update([0.5, 0.5, 0], [1, 3, 1]), [0.25, 0.75, 0])


def test_node_motion_model():
    assert node_steps(12.7, 10.0) == 1 and node_steps(50.0, 10.0) == 5
    b = np.zeros(10)
    b[2] = 1.0
    p = node_prediction(b, 2, 1.0)
    assert np.argmax(p) == 4 and np.isclose(p.sum(), 1.0)
    assert np.isclose(p[3], p[5]) and p[3] > p[6]
    assert node_prediction(b, 9, 1.0).sum() < 0.5  # mass leaves the mapped nodes


def test_combine_levels_and_helpers():
    node_prior = np.array([0.5, 0.5, 0.0, 0.0])
    post = combine_levels(node_prior, np.array([0.2, 0.8]), np.array([0, 0, 1, 1]))
    np.testing.assert_allclose(post, [0.5, 0.5, 0, 0])
    fallback = combine_levels(np.zeros(4), np.array([0.2, 0.8]), np.array([0, 0, 1, 1]))
    np.testing.assert_allclose(fallback, [0.1, 0.1, 0.4, 0.4])
    np.testing.assert_allclose(normalise([0, 0]), [0.5, 0.5])
    np.testing.assert_allclose(mix_uniform(np.array([1.0, 0.0]), 0.1), [0.95, 0.05])
    assert np.isclose(entropy(np.full(4, 0.25)), np.log(4))


def test_an_inference_starts_uniform_and_carries_the_distance_short_of_a_node():
    options = dict(gamma=0.1, epsilon=0.05, node_length=1.0, sigma_nodes=1.0)
    log_lik = np.log(np.array([0.2, 0.8]))
    node_submap = np.array([0, 0, 1])
    first = inference_step(Inference(), log_lik, node_submap, False, 5.0, **options)
    # from uniform priors; the distance before the start is not a step
    np.testing.assert_allclose(first.submap_belief, [0.2, 0.8])
    uniform = np.full(3, 1 / 3)
    np.testing.assert_allclose(first.node_belief, combine_levels(uniform, first.submap_belief, node_submap))
    assert (first.tracking, first.steps, first.travel) == (True, 1, 0.0)
    second = inference_step(first, log_lik, node_submap, False, 0.4, **options)
    assert second.steps == 2 and second.travel == pytest.approx(0.4)  # short of a node: carried
    third = inference_step(second, log_lik, node_submap, False, 0.7, **options)
    assert third.travel == pytest.approx(0.1)  # one node step taken, 0.1 m carried
    np.testing.assert_allclose(third.node_belief.sum(), 1.0)


@pytest.mark.parametrize("bad", [-1])
def test_haar_rejects_negative_levels(bad):
    with pytest.raises(ValueError):
        haar_approximation(np.ones(8), bad)


def test_scan_map_keeps_its_submap_sums_equal_to_summing_anew_across_rebuilds():
    from loopgraph.frontend.laser.scan_map import ScanMap

    rng = np.random.default_rng(5)
    scans = rng.uniform(0.5, 8.0, size=(300, 36))
    labels = np.repeat(np.arange(6), 50)  # a new submap (and a rebuild of the space) every 50 scans
    grown = ScanMap(dimension=4)
    rebuilds = 0
    for k, ranges in enumerate(scans):
        new = k > 0 and labels[k] != labels[k - 1]
        rebuilds += grown.add(1000 + k, int(labels[k]), k // 10, ranges, new) is not None
        n = k + 1
        kept = grown.submap_sums(n, int(labels[k]) + 1)
        fresh = submap_sums(grown.eigenframes[:n], grown.submap_labels[:n], int(labels[k]) + 1)
        for a, b in zip(kept, fresh, strict=True):
            assert np.array_equal(a, b)
    assert rebuilds == 6 and grown.slots == 300 and grown.frame_index(299) == 1299
    np.testing.assert_array_equal(grown.node_labels, np.arange(300) // 10)
    with pytest.raises(ValueError, match="fixed beam count: 36 then 35"):
        grown.add(1300, 5, 30, scans[0][:35], False)
