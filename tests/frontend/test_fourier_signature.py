"""Fourier Signature: heading invariance of magnitudes and heading from phase."""

import numpy as np
import pytest

from loopgraph.frontend.descriptors.fourier_signature import (
    fourier_signature,
    relative_heading,
    signature_distance,
    signature_magnitudes,
)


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
