"""Procrustes shape difference between two point sets (the map-quality measure of Payá et al.).

Payá et al. compare the shape of an estimated map (or trajectory) with the ground truth after
removing translation, scale and rotation: both sets are centred, scaled to unit Frobenius norm,
and the first is rotated and scaled onto the second by orthogonal Procrustes. The shape
difference ``mu`` is the remaining sum of squared differences, in ``[0, 1]`` (0: same shape).
This is what ``scipy.spatial.procrustes`` calls the *disparity*; the result equals it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from loopgraph.frontend.types import Trajectory

__all__ = ["ProcrustesResult", "procrustes", "shape_difference", "trajectory_shape_difference"]


@dataclass(frozen=True)
class ProcrustesResult:
    """Both point sets in the common normalised frame, and their shape difference.

    Attributes
    ----------
    reference : ndarray, shape (N, d)
        The first set, centred and scaled to unit Frobenius norm.
    aligned : ndarray, shape (N, d)
        The second set after centring, rotation and scaling onto ``reference``.
    mu : float
        ``sum((reference - aligned)**2)``, in [0, 1].
    """

    reference: np.ndarray
    aligned: np.ndarray
    mu: float


def _normalised(points: np.ndarray, name: str) -> np.ndarray:
    centred = points - points.mean(axis=0)
    norm = np.linalg.norm(centred)
    if norm == 0.0:
        raise ValueError(f"{name} points all coincide: their shape is undefined")
    return centred / norm


def procrustes(reference: np.ndarray, other: np.ndarray, allow_reflection: bool = True) -> ProcrustesResult:
    """Procrustes superimposition of ``other`` onto ``reference``.

    Parameters
    ----------
    reference, other : array_like, shape (N, d)
        Corresponding points (N >= 2); a (N, 1) column is treated as 1-D points.
    allow_reflection : bool
        True (default) allows an improper orthogonal matrix, as ``scipy.spatial.procrustes``
        and MATLAB's ``procrustes``; False restricts the alignment to rotations.

    Returns
    -------
    ProcrustesResult
    """
    a = np.asarray(reference, dtype=np.float64)
    b = np.asarray(other, dtype=np.float64)
    if a.ndim != 2 or a.shape != b.shape or a.shape[0] < 2:
        raise ValueError(
            f"procrustes needs two (N, d) arrays of one shape with N >= 2, got {a.shape}, {b.shape}"
        )
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("procrustes input contains NaN or inf")
    a, b = _normalised(a, "reference"), _normalised(b, "other")
    # Orthogonal Procrustes: R = U V^T from the SVD of b^T a; the optimal scale is sum(singular values).
    U, S, Vt = np.linalg.svd(b.T @ a)
    if not allow_reflection and np.linalg.det(U @ Vt) < 0:
        U[:, -1] *= -1.0
        S = S.copy()
        S[-1] *= -1.0
    R = U @ Vt
    aligned = (b @ R) * S.sum()
    return ProcrustesResult(reference=a, aligned=aligned, mu=float(np.sum((a - aligned) ** 2)))


def shape_difference(reference: np.ndarray, other: np.ndarray, allow_reflection: bool = True) -> float:
    """The Procrustes shape difference ``mu`` of two (N, d) point sets (see ``procrustes``)."""
    return procrustes(reference, other, allow_reflection).mu


def trajectory_shape_difference(est: Trajectory, ref: Trajectory, planar: bool = True) -> float:
    """``mu`` between the positions of associated trajectories (x, y only when ``planar``).

    Reflections are not allowed: a mirrored map is not the same map.
    """
    if len(est) != len(ref):
        raise ValueError(f"trajectories must be associated (same length), got {len(est)} and {len(ref)}")
    cols = slice(0, 2) if planar else slice(0, 3)
    return shape_difference(ref.positions[:, cols], est.positions[:, cols], allow_reflection=False)
