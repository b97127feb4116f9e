"""Fourier Signature of a panoramic image (Payá et al. 2009, used in seed 003).

Each row of an equirectangular panorama is a periodic signal over the bearing, so a rotation of
the robot about its vertical axis shifts every row circularly. The Fourier Signature keeps, per
row, the first ``k`` coefficients of the row's DFT: their magnitudes do not change under the
shift (a heading-invariant place descriptor) and their phases change by ``k * dtheta`` (the shift
theorem), which gives the relative heading between two views of the same place.

Column convention (``frontend.datasets.synthetic``, and panoramas as photographs read):
column ``c`` looks along bearing ``-2 pi c / W``, clockwise from the robot's forward axis.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "to_grey",
    "fourier_signature",
    "signature_magnitudes",
    "signature_distance",
    "squared_distances",
    "signature_score",
    "relative_heading",
]


def to_grey(image: np.ndarray) -> np.ndarray:
    """Grey image in [0, 1], shape (H, W), float64, from (H, W) or (H, W, 3) uint8 RGB."""
    image = np.asarray(image)
    if image.ndim == 3:
        # ITU-R BT.601 luma weights, as OpenCV's RGB2GRAY; a float64 (H W, 3) matrix times the weights
        # is one BLAS matrix-vector product (uint8 @ float64 takes numpy's slow generic loop)
        luma = image.reshape(-1, 3).astype(np.float64) @ np.array([0.299, 0.587, 0.114])
        return luma.reshape(image.shape[:2]) / 255.0
    return np.asarray(image, dtype=np.float64) / 255.0


def fourier_signature(image: np.ndarray, components: int = 32, rows: int | None = None) -> np.ndarray:
    """Per-row DFT coefficients 0 .. components-1 of a panorama.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, 3), uint8
        Equirectangular panorama; columns span 360 degrees.
    components : int
        Coefficients kept per row (the paper's experiments use 32).
    rows : int or None
        If given, the panorama is first resized to this many rows (area averaging), which
        shrinks the descriptor; None keeps every row as in the paper.

    Returns
    -------
    ndarray, shape (H', components), complex128
        ``F[n, k] = sum_c I[n, c] exp(-2 pi i k c / W)``.
    """
    grey = to_grey(image)
    if rows is not None and rows != grey.shape[0]:
        if not 0 < rows <= grey.shape[0]:
            raise ValueError(f"rows must be in (0, {grey.shape[0]}], got {rows}")
        edges = np.linspace(0, grey.shape[0], rows + 1).round().astype(int)
        grey = np.add.reduceat(grey, edges[:-1], axis=0) / np.diff(edges)[:, None]
    width = grey.shape[1]
    if not 1 <= components <= width // 2:
        raise ValueError(f"components must be in [1, {width // 2}] for width {width}, got {components}")
    return np.fft.rfft(grey, axis=1)[:, :components]


def signature_magnitudes(signature: np.ndarray, normalize: bool = True) -> np.ndarray:
    """Heading-invariant part of a signature: the magnitudes, flattened.

    Parameters
    ----------
    signature : ndarray, shape (H, k), complex
    normalize : bool
        Scale to unit Euclidean norm. Not in the paper: it makes the distance insensitive to a
        global change of image gain (illumination between visits) and bounds it to [0, sqrt 2].

    Returns
    -------
    ndarray, shape (H * k,), float64
    """
    magnitudes = np.abs(signature).ravel()
    if normalize:
        norm = np.linalg.norm(magnitudes)
        magnitudes = magnitudes / norm if norm > 0 else magnitudes
    return magnitudes


def signature_distance(query: np.ndarray, database: np.ndarray) -> np.ndarray:
    """Euclidean distance of eq. 1 between one magnitude vector and many, element-wise (exact).

    The reference formula; it builds an ``(M, D)`` difference, so a retrieval over a growing
    database uses ``squared_distances`` instead.

    Parameters
    ----------
    query : ndarray, shape (D,)
    database : ndarray, shape (M, D)

    Returns
    -------
    ndarray, shape (M,)
    """
    database = np.atleast_2d(database)
    return np.sqrt(np.maximum(((database - query) ** 2).sum(axis=1), 0.0))


def squared_distances(
    query: np.ndarray, database: np.ndarray, database_sq_norms: np.ndarray, query_sq_norm: float | None = None
) -> np.ndarray:
    """Squared distance of eq. 1, ``|q - d|^2 = |q|^2 + |d|^2 - 2 q.d``, by one matrix-vector product.

    No ``(M, D)`` temporary: the cost is one pass over ``database``. The expansion loses the
    difference's leading bits when ``q`` and ``d`` are close (absolute error about
    ``1e-16 (|q|^2 + |d|^2)``, so a distance near 0 comes out about 1e-8 instead of 0); the result
    is clipped at 0.

    Parameters
    ----------
    query : ndarray, shape (D,)
    database : ndarray, shape (M, D)
        A view is fine (e.g. the used rows of a preallocated matrix).
    database_sq_norms : ndarray, shape (M,)
        ``|d|^2`` of each row, computed once when the row was stored.
    query_sq_norm : float or None
        ``|q|^2``; computed when None.

    Returns
    -------
    ndarray, shape (M,), float64
    """
    q_sq = float(query @ query) if query_sq_norm is None else float(query_sq_norm)
    return np.maximum(q_sq + database_sq_norms - 2.0 * (database @ query), 0.0)


def signature_score(squared: np.ndarray, query_sq_norm: float, normalize: bool = True) -> np.ndarray:
    """Similarity in [0, 1] from the squared eq. 1 distances of one query, decreasing in the distance.

    Parameters
    ----------
    squared : ndarray, shape (M,)
        ``D^2`` to each database frame.
    query_sq_norm : float
        ``|q|^2`` of the query's magnitude vector.
    normalize : bool
        Whether the magnitudes are unit-norm (``signature_magnitudes``).

    Returns
    -------
    ndarray, shape (M,)
        Unit-norm magnitudes: ``1 - D^2 / 2``, their cosine similarity (non-negative vectors, so in
        [0, 1]; clipped against rounding). Raw magnitudes (the paper's): ``1 / (1 + D^2 / (2
        |q|^2))``, the distance relative to the query's own magnitude, so that the scale does not
        depend on the image size or exposure. Both read ``1 - D^2 / (2 |q|^2)`` to first order, so
        a score threshold such as 0.985 means about the same relative distance (0.17) in both, and
        the raw score never clips: it keeps eq. 1's order for every candidate.
    """
    if normalize:
        return np.clip(1.0 - squared / 2.0, 0.0, 1.0)
    scale = 2.0 * query_sq_norm if query_sq_norm > 0 else 2.0  # an all-black query: absolute scale
    return 1.0 / (1.0 + squared / scale)


def relative_heading(
    query: np.ndarray, match: np.ndarray, resolution: int = 2048
) -> tuple[float, float]:
    """Heading of the query view relative to the match view, from the signatures' phases.

    If the query robot is turned by ``dtheta`` (counter-clockwise) with respect to the match
    robot, its columns show what the match saw ``dtheta W / 2 pi`` columns earlier (clockwise
    columns), so ``F_q[n, k] = F_m[n, k] exp(-i k dtheta)``. The estimate maximises the
    correlation ``C(d) = Re sum_{n,k>=1} F_q[n,k] conj(F_m[n,k]) exp(i k d)`` over a grid of
    ``resolution`` angles, refined by a parabola through the peak.

    Parameters
    ----------
    query, match : ndarray, shape (H, k), complex
        Fourier Signatures of the two panoramas (same shape).
    resolution : int
        Number of candidate angles over 2 pi.

    Returns
    -------
    dtheta : float
        Relative heading [rad] in [-pi, pi): yaw of the query body in the match body frame.
    sharpness : float
        Peak correlation over the summed magnitudes, in [0, 1]; 1 when the views are the same
        image rotated.
    """
    if query.shape != match.shape:
        raise ValueError(f"signatures differ in shape: {query.shape} vs {match.shape}")
    cross = (query[:, 1:] * np.conj(match[:, 1:])).sum(axis=0)  # (k-1,)
    if query.shape[1] > resolution:
        raise ValueError(f"resolution {resolution} is below the {query.shape[1]} coefficients per row")
    # C(2 pi p / R) = Re sum_k cross[k] exp(2 pi i k p / R) for every p at once: an inverse DFT of
    # the zero-padded cross spectrum (R log R operations instead of an (R, k) matrix of exponentials)
    spectrum = np.zeros(resolution, dtype=np.complex128)
    spectrum[1 : query.shape[1]] = cross
    corr = resolution * np.fft.ifft(spectrum).real
    peak = int(np.argmax(corr))
    left, centre, right = corr[peak - 1], corr[peak], corr[(peak + 1) % resolution]
    denom = left - 2.0 * centre + right
    offset = 0.5 * (left - right) / denom if denom < 0 else 0.0
    dtheta = (peak + offset) * (2.0 * np.pi / resolution)
    total = np.abs(query[:, 1:]).ravel() @ np.abs(match[:, 1:]).ravel()
    sharpness = float(np.clip(centre / total, 0.0, 1.0)) if total > 0 else 0.0
    return float((dtheta + np.pi) % (2.0 * np.pi) - np.pi), sharpness
