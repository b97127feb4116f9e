"""The PCA map space over all scans so far (section 4.2, eqs. 1-4).

The mean frame (eq. 1) and the eigenvectors of the scans' covariance (eq. 2) follow from three
running sums, the count, the sum of the scans and their scatter matrix, so the space can be
recomputed *exactly* at any time in ``O(B^3)`` for ``B`` beams, whatever the number of scans;
the paper recomputes a batch PCA over all scans (its cost grows with the number of frames,
Fig. 22). The sums are kept relative to the first scan for numerical accuracy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["MapSpace", "ScanScatter", "project"]


@dataclass(frozen=True)
class MapSpace:
    """A map space: mean frame and leading eigenvectors.

    Attributes
    ----------
    mean : ndarray, shape (B,)
        Average frame ``Psi_t`` of eq. 1 [m].
    basis : ndarray, shape (B, K)
        Orthonormal eigenvectors ``u^1 .. u^K`` of eq. 2 as columns, by decreasing eigenvalue.
    eigenvalues : ndarray, shape (K,)
        Their eigenvalues (variance along each) [m^2].
    explained : float
        Fraction of the total variance the K vectors account for (Fig. 15).
    frames : int
        Number of scans the space was computed from.
    """

    mean: np.ndarray
    basis: np.ndarray
    eigenvalues: np.ndarray
    explained: float
    frames: int


def project(scans: np.ndarray, space: MapSpace) -> np.ndarray:
    """Eigenframes ``W = U^T (s - Psi)`` (eqs. 3-4).

    Parameters
    ----------
    scans : ndarray, shape (B,) or (N, B)
        Range vectors [m].
    space : MapSpace

    Returns
    -------
    ndarray, shape (K,) or (N, K)
    """
    return (np.asarray(scans, dtype=np.float64) - space.mean) @ space.basis


class ScanScatter:
    """Running count, sum and scatter of range vectors, for an exact PCA at any time.

    Parameters
    ----------
    beams : int
        Length ``B`` of every range vector.
    """

    def __init__(self, beams: int) -> None:
        if beams < 1:
            raise ValueError(f"beams must be >= 1, got {beams}")
        self.beams = beams
        self.count = 0
        self._origin = np.zeros(beams)
        self._sum = np.zeros(beams)
        self._scatter = np.zeros((beams, beams))

    def add(self, scan: np.ndarray) -> None:
        """Accumulate one range vector, shape (B,) [m]."""
        s = np.asarray(scan, dtype=np.float64)
        if s.shape != (self.beams,):
            raise ValueError(f"scan must have shape ({self.beams},), got {s.shape}")
        if self.count == 0:
            self._origin = s.copy()
        d = s - self._origin
        self._sum += d
        self._scatter += np.outer(d, d)
        self.count += 1

    def mean(self) -> np.ndarray:
        """Average frame of eq. 1, shape (B,) [m]."""
        if self.count == 0:
            raise ValueError("no scan accumulated")
        return self._origin + self._sum / self.count

    def covariance(self) -> np.ndarray:
        """Population covariance of the accumulated scans, shape (B, B) [m^2]."""
        if self.count == 0:
            raise ValueError("no scan accumulated")
        m = self._sum / self.count
        return self._scatter / self.count - np.outer(m, m)

    def space(self, dimension: int) -> MapSpace:
        """The map space of the scans so far with ``dimension`` = lambda eigenvectors.

        Fewer vectors are kept when there are fewer beams; the covariance's eigenvectors are
        those of the mean-subtracted scans (the paper's ``phi_ij``), so this equals a batch PCA.
        """
        if dimension < 1:
            raise ValueError(f"dimension must be >= 1, got {dimension}")
        cov = self.covariance()
        k = min(dimension, self.beams)
        values, vectors = np.linalg.eigh(cov)  # ascending
        values, vectors = values[::-1][:k], vectors[:, ::-1][:, :k]
        total = float(np.trace(cov))
        explained = float(values.sum() / total) if total > 0 else 1.0
        return MapSpace(
            self.mean(), np.ascontiguousarray(vectors), np.maximum(values, 0.0), explained, self.count
        )
