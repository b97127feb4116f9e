"""Visual distance of two images from SIFT matches and their global angular alignment (seed 000, eq. 4).

Features are SIFT keypoints (``cv2.SIFT_create``) matched by nearest neighbour with Lowe's ratio
test. On an equirectangular panorama a feature's column is its bearing, ``alpha = 2 pi c / W``,
and a rotation of the robot shifts every column by the same amount, so the *global angular
alignment* of two views is the circular mean of the matches' angle differences, and what is left
after removing it, ``|dalpha_i|``, measures how far the matches' configuration is from a pure
rotation. Eq. 4:

    d_V = (1 / N) * ((n_1 + n_2) / 2) * (sum_i |dalpha_i| / N)

with ``N`` matches and ``n_1, n_2`` features: fewer matches relative to the features found, or a
less consistent configuration, make the distance larger. Below ``min_matches`` matches the
distance is infinite (a handful of chance matches could otherwise align perfectly).

Column convention (``frontend.descriptors.fourier_signature``): a robot turned by ``dtheta``
counter-clockwise sees at column ``c + dtheta W / 2 pi`` what it saw at ``c``, so the alignment is
the query's heading in the match's frame. On a pinhole image the column angle is only a
horizontal position (the alignment is then a shift, not a rotation). The paper also matches
vertical column segments; they are not used here.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["Features", "VisualDistance", "sift_features", "match_features", "visual_distance"]


@dataclass(frozen=True)
class Features:
    """SIFT features of one image.

    Attributes
    ----------
    angles : ndarray, shape (n,), float64
        Column angle of each keypoint, ``2 pi x / W`` [rad] in [0, 2 pi).
    descriptors : ndarray, shape (n, 128), float32
    sq_norms : ndarray, shape (n,), float32
        Squared norm of each descriptor (for the distance expansion).
    points : ndarray, shape (n, 2), float64
        Pixel coordinates ``(u, v)`` of each keypoint [pixels].
    """

    angles: np.ndarray
    descriptors: np.ndarray
    sq_norms: np.ndarray
    points: np.ndarray

    def __len__(self) -> int:
        return len(self.angles)


@dataclass(frozen=True)
class VisualDistance:
    """Eq. 4 for one image pair.

    Attributes
    ----------
    distance : float
        ``d_V`` (inf below the minimum number of matches).
    matches : int
        ``N``.
    alignment : float
        Circular mean of the matches' angle differences (query minus match) [rad] in [-pi, pi);
        0 without matches.
    residual : float
        Mean ``|dalpha_i|`` after the alignment [rad].
    """

    distance: float
    matches: int
    alignment: float
    residual: float


def sift_features(image: np.ndarray, max_features: int = 500) -> Features:
    """SIFT keypoints of an image, at most ``max_features`` (the strongest).

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, 3), uint8 (RGB)
    max_features : int
    """
    grey = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    sift = cv2.SIFT_create(nfeatures=max_features)
    keypoints, descriptors = sift.detectAndCompute(grey, None)
    if descriptors is None or not keypoints:
        empty = np.zeros((0, 128), np.float32)
        return Features(np.zeros(0), empty, np.zeros(0, np.float32), np.zeros((0, 2)))
    points = np.array([k.pt for k in keypoints], dtype=np.float64)
    angles = np.mod(2.0 * np.pi * points[:, 0] / grey.shape[1], 2.0 * np.pi)
    descriptors = np.ascontiguousarray(descriptors, dtype=np.float32)
    return Features(angles, descriptors, np.einsum("ij,ij->i", descriptors, descriptors), points)


def match_features(query: Features, match: Features, ratio: float = 0.8) -> np.ndarray:
    """Nearest-neighbour matches passing Lowe's ratio test, each match feature used once.

    Returns
    -------
    ndarray, shape (N, 2), int
        ``(query feature, match feature)`` index pairs, in query feature order.
    """
    if len(query) == 0 or len(match) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    sq = query.sq_norms[:, None] + match.sq_norms[None, :] - 2.0 * (query.descriptors @ match.descriptors.T)
    rows = np.arange(len(query))
    best = np.argmin(sq, axis=1)  # two linear passes for the two nearest: cheaper than a partition
    d_best = np.maximum(sq[rows, best], 0.0)
    sq[rows, best] = np.inf
    d_second = np.maximum(sq.min(axis=1), 0.0)
    good = np.flatnonzero(d_best < (ratio**2) * d_second)  # squared distances: squared ratio
    pairs = np.stack([good, best[good]], 1)
    # a match feature claimed twice keeps its closer query feature
    keep = np.lexsort((d_best[good], pairs[:, 1]))
    first = np.ones(len(keep), dtype=bool)
    first[1:] = pairs[keep[1:], 1] != pairs[keep[:-1], 1]
    return pairs[np.sort(keep[first])].astype(np.int64)


def visual_distance(
    query: Features, match: Features, ratio: float = 0.8, min_matches: int = 8
) -> VisualDistance:
    """Eq. 4 between two images' features, with their global angular alignment.

    Parameters
    ----------
    query, match : Features
    ratio : float
        Lowe's ratio test threshold.
    min_matches : int
        Fewer matches than this give an infinite distance.
    """
    pairs = match_features(query, match, ratio)
    n = len(pairs)
    if n == 0:
        return VisualDistance(float("inf"), 0, 0.0, float("inf"))
    diff = query.angles[pairs[:, 0]] - match.angles[pairs[:, 1]]
    alignment = float(np.angle(np.exp(1j * diff).mean()))
    residual = float(np.abs(np.angle(np.exp(1j * (diff - alignment)))).mean())
    alignment = float((alignment + np.pi) % (2.0 * np.pi) - np.pi)
    if n < min_matches:
        return VisualDistance(float("inf"), n, alignment, residual)
    distance = (1.0 / n) * (0.5 * (len(query) + len(match))) * residual
    return VisualDistance(float(distance), n, alignment, residual)
