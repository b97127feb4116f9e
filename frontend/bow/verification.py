"""Geometric check of matched bearings (not in seed 002) and the relative heading between two places.

Verification: RANSAC of a bilinear epipolar constraint ``b_q^T E b_m = 0`` between matched unit
bearings (query ``b_q``, match ``b_m``), each hypothesis by the linear 8-point solution on the
sphere. ``E`` is not projected onto the essential manifold, so the same test holds for a pinhole
camera whose field of view is only assumed (``E`` is then a fundamental matrix in the assumed
bearings). A pair is an inlier when both bearings lie within ``threshold`` of the other's
epipolar great circle.

Heading: a far landmark at azimuth ``a_m`` in the match body is at ``a_q = a_m - theta`` in the
query body rotated by ``theta`` (the heading of ``T_match_query``); ``theta`` is the circular
medoid of ``a_m - a_q`` over the pairs (robust to half of them being wrong or near).
"""

from __future__ import annotations

import numpy as np

__all__ = ["epipolar_inliers", "relative_heading"]


def _fit(bq: np.ndarray, bm: np.ndarray) -> np.ndarray:
    """Least-squares ``E`` (..., 3, 3), unit Frobenius norm, from pairs (..., K, 3) with K >= 8."""
    a = (bq[..., :, :, None] * bm[..., :, None, :]).reshape(*bq.shape[:-1], 9)
    _, _, vh = np.linalg.svd(a)
    return vh[..., -1, :].reshape(*bq.shape[:-2], 3, 3)


def _errors(e: np.ndarray, bq: np.ndarray, bm: np.ndarray) -> np.ndarray:
    """Sine of the larger of the two angles to the epipolar great circles, shape (H, K)."""
    n_m = np.einsum("hij,kj->hki", e, bm)  # normal of b_q's circle
    n_q = np.einsum("hji,kj->hki", e, bq)  # normal of b_m's circle
    r = np.abs(np.einsum("hki,ki->hk", n_m, bq))
    return np.maximum(r / np.maximum(np.linalg.norm(n_m, axis=2), 1e-12),
                      r / np.maximum(np.linalg.norm(n_q, axis=2), 1e-12))


def epipolar_inliers(
    bq: np.ndarray, bm: np.ndarray, threshold_deg: float, iterations: int, seed: int
) -> np.ndarray:
    """Inlier mask of matched bearing pairs under the best RANSAC epipolar model, shape (K,), bool.

    Fewer than 9 pairs (a minimal sample of 8 proves nothing) give no inlier.

    Parameters
    ----------
    bq, bm : ndarray, shape (K, 3)
        Unit bearings of the same words in the query and the match.
    threshold_deg : float
        Inlier distance to the epipolar great circle [deg].
    iterations : int
        RANSAC hypotheses.
    seed : int
        Seed of the samples.
    """
    bq = np.asarray(bq, dtype=np.float64).reshape(-1, 3)
    bm = np.asarray(bm, dtype=np.float64).reshape(-1, 3)
    k = len(bq)
    if k < 9:
        return np.zeros(k, dtype=bool)
    rng = np.random.default_rng(seed)
    sample = np.argsort(rng.random((iterations, k)), axis=1)[:, :8]
    models = _fit(bq[sample], bm[sample])
    tol = np.sin(np.radians(threshold_deg))
    inliers = _errors(models, bq, bm) < tol  # (H, K)
    best = inliers[np.argmax(inliers.sum(axis=1))]
    if best.sum() >= 8:  # refit on the consensus set, keep it if it explains more
        refined = _errors(_fit(bq[best], bm[best])[None], bq, bm)[0] < tol
        if refined.sum() >= best.sum():
            best = refined
    return best


def relative_heading(bq: np.ndarray, bm: np.ndarray) -> float:
    """Heading of the query body in the match body [rad], in (-pi, pi]; 0 without pairs.

    Parameters
    ----------
    bq, bm : ndarray, shape (K, 3)
        Unit bearings of matched features in the query and the match.
    """
    bq = np.asarray(bq, dtype=np.float64).reshape(-1, 3)
    bm = np.asarray(bm, dtype=np.float64).reshape(-1, 3)
    if not len(bq):
        return 0.0
    d = np.arctan2(bm[:, 1], bm[:, 0]) - np.arctan2(bq[:, 1], bq[:, 0])
    spread = np.abs(np.angle(np.exp(1j * (d[:, None] - d[None, :])))).sum(axis=1)
    return float(np.angle(np.exp(1j * d[np.argmin(spread)])))
