"""Fourier Signature: heading invariance of magnitudes, heading from phase, and method fs's scoring."""

import logging

import numpy as np
import pytest

from loopgraph.frontend.descriptors.fourier_signature import (
    fourier_signature,
    relative_heading,
    signature_distance,
    signature_magnitudes,
    signature_score,
    squared_distances,
)
from loopgraph.frontend.methods.fourier_signature import (
    FourierSignatureConfig,
    FourierSignatureMethod,
    top_candidates,
)
from loopgraph.frontend.types import Frame


def _panorama(seed: int, height: int = 64, width: int = 256) -> np.ndarray:
    rng = np.random.default_rng(seed)
    # Smooth random texture: low-pass filtered noise, so a sub-column shift is well defined.
    noise = rng.random((height, width))
    spectrum = np.fft.rfft(noise, axis=1)
    spectrum[:, 40:] = 0
    smooth = np.fft.irfft(spectrum, n=width, axis=1)
    smooth = (smooth - smooth.min()) / np.ptp(smooth)
    return (smooth * 255).astype(np.uint8)


@pytest.mark.parametrize("shift", [0, 1, 17, 64, 128, 200])
def test_magnitudes_are_invariant_to_heading(shift):
    image = _panorama(0)
    a = signature_magnitudes(fourier_signature(image, 32))
    b = signature_magnitudes(fourier_signature(np.roll(image, shift, axis=1), 32))
    np.testing.assert_allclose(a, b, atol=1e-12)


@pytest.mark.parametrize("shift", [-100, -31, -1, 5, 64, 127])
def test_relative_heading_recovers_the_rotation(shift):
    """A query turned by +d (counter-clockwise) sees at column c what the match saw at c - d W / 2 pi."""
    image = _panorama(1)
    width = image.shape[1]
    query = np.roll(image, shift, axis=1)  # query column c == match column c - shift
    dtheta, sharpness = relative_heading(fourier_signature(query, 32), fourier_signature(image, 32))
    expected = 2 * np.pi * shift / width
    assert abs((dtheta - expected + np.pi) % (2 * np.pi) - np.pi) < 0.25 * 2 * np.pi / width
    assert sharpness > 0.99


def test_different_places_are_far_and_less_sharp():
    a, b = _panorama(2), _panorama(3)
    fa, fb = fourier_signature(a, 32), fourier_signature(b, 32)
    same = signature_distance(signature_magnitudes(fa), signature_magnitudes(fa)[None])[0]
    other = signature_distance(signature_magnitudes(fa), signature_magnitudes(fb)[None])[0]
    assert same == 0.0 and other > 0.05
    assert relative_heading(fa, fb)[1] < 0.9


def test_normalisation_removes_a_gain_change():
    image = _panorama(4)
    darker = (image * 0.6).astype(np.uint8)
    a = signature_magnitudes(fourier_signature(image, 32))
    b = signature_magnitudes(fourier_signature(darker, 32))
    raw_a = signature_magnitudes(fourier_signature(image, 32), normalize=False)
    raw_b = signature_magnitudes(fourier_signature(darker, 32), normalize=False)
    assert np.linalg.norm(a - b) < 0.01 < np.linalg.norm(raw_a - raw_b) / np.linalg.norm(raw_a)


def test_row_reduction_and_bad_arguments():
    image = _panorama(5)
    assert fourier_signature(image, 16, rows=8).shape == (8, 16)
    with pytest.raises(ValueError, match="components"):
        fourier_signature(image, 500)
    with pytest.raises(ValueError, match="rows"):
        fourier_signature(image, 16, rows=1000)


def _frames(places, camera="equirectangular", gain=None):
    """Frames showing panorama ``_panorama(place)``; ``gain[k]`` scales frame k's brightness."""
    out = []
    for k, place in enumerate(places):
        image = _panorama(100 + place)
        if gain is not None:
            image = np.clip(image * gain[k], 0, 255).astype(np.uint8)
        out.append(Frame(index=k, stamp=float(k), image=image, camera=camera))
    return out


def test_squared_distances_agree_with_eq1():
    rng = np.random.default_rng(7)
    database = rng.random((50, 300)) * 40.0
    query = rng.random(300) * 40.0
    exact = signature_distance(query, database) ** 2
    fast = squared_distances(query, database, (database**2).sum(axis=1))
    np.testing.assert_allclose(fast, exact, rtol=1e-10)
    assert squared_distances(database[3], database, (database**2).sum(axis=1))[3] < 1e-9


def test_raw_score_keeps_the_order_of_eq1_and_never_clips():
    # distances up to 20 times the query's norm: the cosine formula would clip most of them to 0
    squared = np.array([0.0, 0.01, 1.0, 4.0, 100.0, 400.0])
    raw = signature_score(squared, query_sq_norm=1.0, normalize=False)
    assert raw[0] == 1.0 and np.all(np.diff(raw) < 0) and raw[-1] > 0
    # the same reading as the cosine near 0: 1 - D^2 / (2 |q|^2) to first order
    assert raw[1] == pytest.approx(signature_score(squared[1:2], 1.0, True)[0], abs=1e-4)
    np.testing.assert_allclose(signature_score(squared * 9.0, 9.0, False), raw)


def test_raw_magnitudes_rank_an_identical_revisit_first():
    """normalize=False (the paper's magnitudes): scores in [0, 1], ordered as eq. 1, revisit first."""
    places = [0, 1, 2, 3, 4, 5, 6, 7, 3]
    gain = [1.0, 0.5, 1.2, 0.8, 0.6, 1.1, 0.9, 0.7, 0.8]  # exposures differ: raw norms differ
    method = FourierSignatureMethod(FourierSignatureConfig(normalize=False, exclusion_window=3))
    detections = [method.observe(f) for f in _frames(places, gain=gain)]
    last = detections[-1]
    scores = [h.score for h in last.candidates]
    assert last.candidates[0].match == 3 and scores[0] == pytest.approx(1.0, abs=1e-9)
    assert all(0.0 <= x <= 1.0 for x in scores) and len(set(scores)) == len(scores)
    # eq. 1 (element-wise, raw magnitudes) ranks the database the same way
    frames = _frames(places, gain=gain)
    mags = [signature_magnitudes(fourier_signature(f.image, 32), normalize=False) for f in frames]
    for q, detection in enumerate(detections[3:], start=3):  # not "frame 0 first" for every query
        exact = signature_distance(mags[q], np.array(mags[: q - 2]))
        assert [h.match for h in detection.candidates] == list(np.argsort(exact, kind="stable"))
    assert last.accepted and last.accepted[0].match == 3


def test_default_scores_are_eq1_cosines_after_the_storage_grows():
    """130 frames (the preallocated storage doubles twice): scores equal 1 - D^2 / 2 of eq. 1."""
    places = [k % 40 for k in range(130)]
    method = FourierSignatureMethod(FourierSignatureConfig(exclusion_window=10, candidates=5))
    frames = _frames(places)
    detections = [method.observe(f) for f in frames]
    mags = np.array([signature_magnitudes(fourier_signature(f.image, 32)) for f in frames])
    for q in (60, 129):
        exact = signature_distance(mags[q], mags[: q - 9])
        cosine = np.clip(1.0 - exact**2 / 2.0, 0.0, 1.0)
        got = detections[q].candidates
        assert [h.match for h in got] == list(np.argsort(-cosine, kind="stable")[:5])
        np.testing.assert_allclose([h.score for h in got], cosine[[h.match for h in got]], atol=1e-14)
        assert places[got[0].match] == places[q] and got[0].score == pytest.approx(1.0, abs=1e-12)


def test_top_candidates_equal_a_stable_argsort_with_ties():
    rng = np.random.default_rng(3)
    for m, k in [(1, 10), (10, 10), (11, 10), (500, 10), (500, 1), (1000, 37)]:
        scores = rng.integers(0, 5, size=m).astype(float)  # many ties
        np.testing.assert_array_equal(top_candidates(scores, k), np.argsort(-scores, kind="stable")[:k])


def test_warns_once_about_a_camera_that_is_not_a_panorama(caplog):
    logger = "loopgraph.frontend.methods.fourier_signature"
    method = FourierSignatureMethod(FourierSignatureConfig(exclusion_window=2))
    with caplog.at_level(logging.WARNING, logger=logger):
        for f in _frames([0, 1, 2, 3, 0]):
            method.observe(f)
    assert caplog.records == []
    method.reset()
    with caplog.at_level(logging.WARNING, logger=logger):
        for f in _frames([0, 1, 2, 3, 0], camera="pinhole"):
            method.observe(f)
    warnings = [r for r in caplog.records if r.name == logger]
    assert len(warnings) == 1 and warnings[0].levelno == logging.WARNING
    assert "equirectangular" in warnings[0].getMessage() and "'pinhole'" in warnings[0].getMessage()
