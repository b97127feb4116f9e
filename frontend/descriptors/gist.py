"""Gist-Gabor descriptor of a panorama, made heading-invariant by horizontal blocks (seed 003).

Payá et al. compare the Fourier Signature with Gist-Gabor (Oliva and Torralba's "gist": the energy
of a bank of Gabor filters at several scales and orientations, averaged over blocks of the
image). The paper does not spell out how its panoramic gist is made heading-invariant; here the
blocks are *horizontal* bands of rows spanning all 360 degrees: a rotation of the robot shifts the
columns circularly, which leaves each band's mean energy unchanged, so the vector is
heading-invariant. The number of bands is the
"number of components" knob of the paper's Fig. 2 ("the size of the mask", since fewer bands
mean taller blocks); the vector has ``scales * orientations * blocks`` values.

The same energies averaged over vertical column cells instead (``profile``, shape (F, C)) give the
heading: the circular column shift that aligns two profiles (``frontend.descriptors.column_shift``).

Filters are built in the frequency domain (a log-Gabor: Gaussian in log radial frequency and in
angle), applied by one FFT of the image and one inverse FFT per filter. The FFT is circular along
the columns, exactly right for a 360-degree panorama; the rows are mirrored first so that the top
and bottom do not wrap into each other. The image is first resized by area averaging to
``height`` rows (32 by default, and the width in proportion: 32 x 128 for the synthetic world's
128 x 512) to keep the cost low, as gist implementations do; the paper does not state its
resolution.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

from loopgraph.frontend.descriptors.column_shift import column_cells
from loopgraph.frontend.descriptors.fourier_signature import to_grey

__all__ = ["gabor_bank", "gabor_energies", "gist"]


@functools.lru_cache(maxsize=8)
def gabor_bank(rows: int, cols: int, scales: int = 4, orientations: int = 8) -> np.ndarray:
    """Log-Gabor transfer functions for an ``fft2`` of a (rows, cols) image, shape (S*O, rows, cols).

    Centre frequencies ``0.25 / 2**s`` cycles per pixel (s = 0 .. scales-1), one octave apart;
    orientations ``pi o / orientations``. Radial bandwidth sigma 0.55 in log frequency (about one
    octave at half height), angular sigma ``pi / orientations / 1.2`` (neighbours overlap at
    about half height). Each filter passes one half-plane only (orientation ``o`` and not
    ``o + pi``), so that its response is analytic: its modulus is the local energy, not a
    rectified oscillation. Read-only; cached per size.
    """
    fy = np.fft.fftfreq(rows)[:, None]
    fx = np.fft.fftfreq(cols)[None, :]
    radius = np.hypot(fx, fy)
    radius[0, 0] = 1.0  # the DC term gets no weight below (log 1 / f0 is far from every band)
    angle = np.arctan2(fy, fx)
    bank = np.empty((scales * orientations, rows, cols))
    sigma_angle = np.pi / orientations / 1.2
    for s in range(scales):
        radial = np.exp(-(np.log(radius / (0.25 / 2**s)) ** 2) / (2 * 0.55**2))
        radial[0, 0] = 0.0
        for o in range(orientations):
            d = np.angle(np.exp(1j * (angle - np.pi * o / orientations)))
            bank[s * orientations + o] = radial * np.exp(-(d**2) / (2 * sigma_angle**2))
    bank.setflags(write=False)
    return bank


def gabor_energies(image: np.ndarray, height: int = 32, scales: int = 4, orientations: int = 8) -> np.ndarray:
    """Magnitude of each Gabor filter's response at every pixel, shape (S*O, height, W').

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, 3), uint8
        Equirectangular panorama.
    height : int
        Rows after resizing (``W' = round(W * height / H)``); the image is used as is when it is
        not taller.
    """
    grey = to_grey(image)
    rows, cols = grey.shape
    if rows > height:
        cols = max(8, round(cols * height / rows))
        grey = cv2.resize(grey, (cols, height), interpolation=cv2.INTER_AREA)
        rows = height
    grey = grey - grey.mean()
    padded = np.concatenate([grey, grey[::-1]], axis=0)  # mirrored rows: no top-bottom wrap
    spectrum = np.fft.fft2(padded)
    bank = gabor_bank(2 * rows, cols, scales, orientations)
    responses = np.fft.ifft2(spectrum[None] * bank, axes=(1, 2))
    return np.abs(responses[:, :rows, :])


def gist(
    image: np.ndarray,
    blocks: int = 4,
    cells: int = 64,
    height: int = 32,
    scales: int = 4,
    orientations: int = 8,
) -> tuple[np.ndarray, np.ndarray]:
    """Heading-invariant Gist vector and the per-column-cell profile of a panorama.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, 3), uint8
    blocks : int
        Horizontal bands (the paper's number of components).
    cells : int
        Column cells of the heading profile (heading resolution ``2 pi / cells`` before the
        parabolic refinement).
    height, scales, orientations
        See ``gabor_energies``.

    Returns
    -------
    vector : ndarray, shape (S*O*blocks,), float64
        Mean energy of each filter in each band, unit Euclidean norm.
    profile : ndarray, shape (S*O*blocks, cells), float64
        The same energies per column cell (its mean over cells is ``vector`` before scaling).
    """
    energy = gabor_energies(image, height, scales, orientations)
    if not 1 <= blocks <= energy.shape[1]:
        raise ValueError(f"blocks must be in [1, {energy.shape[1]}], got {blocks}")
    edges = np.linspace(0, energy.shape[1], blocks + 1).round().astype(int)
    bands = np.add.reduceat(energy, edges[:-1], axis=1) / np.diff(edges)[None, :, None]  # (F, blocks, W')
    profile = column_cells(bands.reshape(-1, bands.shape[-1]), min(cells, bands.shape[-1]))
    vector = bands.mean(axis=2).ravel()
    norm = np.linalg.norm(vector)
    return (vector / norm if norm > 0 else vector), profile
