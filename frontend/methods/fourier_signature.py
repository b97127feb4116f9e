"""Method ``fs``: Fourier Signature retrieval with heading from phase (Payá et al., seed 003).

Per query panorama: its Fourier Signature (``frontend.descriptors.fourier_signature``), the
distance of eq. 1 to every earlier frame outside a temporal exclusion window, the nearest
neighbour accepted when it is close enough, and the relative heading from the phase of the
matched rows. A hypothesis then becomes a relative-pose constraint: heading from appearance,
translation zero with the covariance of a place's radius (a global descriptor says "same place",
not where in it).

Score: ``1 - D^2 / 2`` where ``D`` is eq. 1's distance between unit-norm magnitude vectors,
i.e. their cosine similarity, in [0, 1] because magnitudes are non-negative. With raw magnitudes
(``normalize=False``, the paper's) it is ``1 / (1 + D^2 / (2 |q|^2))``, the distance relative to
the query's magnitude ``|q|`` (``descriptors.fourier_signature.signature_score``). Either ranks a
query's candidates exactly as eq. 1's similarity ``S = 1 / D`` does.

Cost per query: ``D^2 = |q|^2 + |d|^2 - 2 q.d`` with the database norms stored once, so one
matrix-vector product over the stored magnitudes (a preallocated matrix growing geometrically)
and a linear-time selection of the best candidates; nothing of size (frames, D) is copied.

The descriptor assumes a 360 degree equirectangular panorama (every row periodic); given frames of
another camera model (Lip6 Outdoor is pinhole) it still runs, and logs one warning per run.

Deviations from the paper, and why:

- Magnitudes are scaled to unit norm (``normalize``) so that a global illumination change
  between visits does not move the distance; the paper uses raw magnitudes.
- The decision is a nearest-neighbour threshold, not the paper's four-step topological
  insertion with Th_min (the node structure is built from the optimised graph in
  ``backend.topology``); the threshold plays the role of Th_min.
- The paper weighs particles with the descriptor distance inside Monte-Carlo localisation;
  here the accepted match becomes a factor of the pose graph, optimised by GTSAM.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from loopgraph.frontend.descriptors.fourier_signature import (
    fourier_signature,
    relative_heading,
    signature_magnitudes,
    signature_score,
    squared_distances,
)
from loopgraph.frontend.geometry import se2
from loopgraph.frontend.methods.base import warn_outside_panoramas
from loopgraph.frontend.types import Frame, LoopDetection, LoopHypothesis

__all__ = ["FourierSignatureConfig", "FourierSignatureMethod", "grown", "top_candidates"]

_log = logging.getLogger(__name__)
_PINHOLE_CONSEQUENCE = "its magnitudes are not heading-invariant and the heading from phase is meaningless"


@dataclass(frozen=True)
class FourierSignatureConfig:
    """Parameters of method ``fs``.

    Attributes
    ----------
    components : int
        DFT coefficients kept per row (paper: 32 in its worked example).
    rows : int or None
        Resize the panorama to this many rows first; None keeps all rows (as the paper).
    normalize : bool
        Unit-norm magnitudes (deviation, see the module docstring).
    exclusion_window : int
        Frames just before the query that are never candidates [frames].
    min_score : float
        Accept the nearest neighbour when its score (see the module docstring) is at least this.
    min_sharpness : float
        Reject a match whose phase correlation peak is weaker than this (in [0, 1]).
    candidates : int
        Scored candidates kept per query for precision-recall analysis.
    translation_sigma : float
        Standard deviation of the loop's translation [m]. With the back end's 99 % chi-square
        gate (3.37 sigma for SE(2)) 0.3 m lets a loop through when the two views are up to about
        1 m apart, inside the synthetic world's 1.5 m loop radius; 0.5 m also admitted views
        1.6-1.9 m apart (near misses at doorways), measured on the default world.
    heading_sigma : float
        Standard deviation of the loop's relative heading [rad].
    """

    components: int = 32
    rows: int | None = None
    normalize: bool = True
    exclusion_window: int = 50
    min_score: float = 0.985
    min_sharpness: float = 0.5
    candidates: int = 10
    translation_sigma: float = 0.3
    heading_sigma: float = 0.05

    def __post_init__(self) -> None:
        if self.components < 1:
            raise ValueError(f"components must be >= 1, got {self.components}")
        if self.exclusion_window < 1:
            raise ValueError(f"exclusion_window must be >= 1, got {self.exclusion_window}")
        if not 0.0 <= self.min_score <= 1.0 or not 0.0 <= self.min_sharpness <= 1.0:
            raise ValueError("min_score and min_sharpness must be in [0, 1]")
        if self.candidates < 1:
            raise ValueError(f"candidates must be >= 1, got {self.candidates}")
        if self.translation_sigma <= 0 or self.heading_sigma <= 0:
            raise ValueError("translation_sigma and heading_sigma must be positive")


class FourierSignatureMethod:
    """Nearest-neighbour loop closure on Fourier Signatures; see the module docstring."""

    name: ClassVar[str] = "fs"
    cameras: ClassVar[tuple[str, ...]] = ("equirectangular",)  # every row periodic
    Config: ClassVar[type] = FourierSignatureConfig

    def __init__(self, config: FourierSignatureConfig | None = None) -> None:
        self.config = config or FourierSignatureConfig()
        self.reset()

    def reset(self) -> None:
        """Forget every inserted frame (and re-arm the camera-model warning)."""
        self._count = 0
        self._frame_indices = np.empty(0, dtype=np.int64)  # (capacity,), [:_count] in use
        self._magnitudes = np.empty((0, 0))  # (capacity, D), rows [:_count] in use
        self._sq_norms = np.empty(0)  # (capacity,), |row|^2
        self._signatures: list[np.ndarray] = []
        self._accepted: list[LoopHypothesis] = []
        self._warned_camera = False

    def _information(self) -> np.ndarray:
        c = self.config
        return np.diag([c.translation_sigma**-2, c.translation_sigma**-2, c.heading_sigma**-2])

    def _check_camera(self, frame: Frame) -> None:
        if not self._warned_camera:
            self._warned_camera = warn_outside_panoramas(
                _log, self, frame, _PINHOLE_CONSEQUENCE, "each row periodic"
            )

    def _rank(self, magnitudes: np.ndarray, sq_norm: float, index: int):
        """The best stored frames for a query, ``(slots, distances, scores)``, shape (C,) each.

        Only frames at least ``exclusion_window`` before ``index``; best first, ties by slot.
        """
        c, n = self.config, self._count
        eligible = np.flatnonzero(self._frame_indices[:n] <= index - c.exclusion_window)
        if not len(eligible):
            return eligible, np.empty(0), np.empty(0)
        squared = squared_distances(magnitudes, self._magnitudes[:n], self._sq_norms[:n], sq_norm)[eligible]
        scores = signature_score(squared, sq_norm, c.normalize)
        best = top_candidates(scores, c.candidates)
        return eligible[best], np.sqrt(squared[best]), scores[best]

    def observe(self, frame: Frame) -> LoopDetection:
        """Score ``frame`` against the frames before the exclusion window, then insert it."""
        if frame.image is None:
            raise ValueError(f"method fs needs a panorama, frame {frame.index} has no image")
        self._check_camera(frame)
        c = self.config
        signature = fourier_signature(frame.image, c.components, c.rows)
        magnitudes = signature_magnitudes(signature, c.normalize)
        if self._count and len(magnitudes) != self._magnitudes.shape[1]:
            raise ValueError(
                f"frame {frame.index}: descriptor of {len(magnitudes)} values, earlier frames "
                f"{self._magnitudes.shape[1]}; method fs needs one image size"
            )
        sq_norm = float(magnitudes @ magnitudes)
        candidates: list[LoopHypothesis] = []
        accepted: list[LoopHypothesis] = []
        diagnostics: dict[str, float] = {}
        slots, distances, scores = self._rank(magnitudes, sq_norm, frame.index)
        for rank, slot in enumerate(slots):
            evidence = {"distance": float(distances[rank]), "rank": float(rank)}
            T = info = None
            if rank == 0:
                dtheta, sharpness = relative_heading(signature, self._signatures[slot])
                evidence.update(dtheta=dtheta, sharpness=sharpness)
                T, info = se2(0.0, 0.0, dtheta), self._information()
            match, score = int(self._frame_indices[slot]), float(scores[rank])
            candidates.append(LoopHypothesis(frame.index, match, score, self.name, evidence, T, info))
        if candidates:
            best = candidates[0]
            diagnostics = {"best_score": best.score, "best_distance": best.evidence["distance"]}
            if best.score >= c.min_score and best.evidence["sharpness"] >= c.min_sharpness:
                accepted.append(best)
                self._accepted.append(best)
        self._store(frame.index, signature, magnitudes, sq_norm)
        return LoopDetection(frame.index, tuple(candidates), tuple(accepted), diagnostics)

    def _store(self, index: int, signature: np.ndarray, magnitudes: np.ndarray, sq_norm: float) -> None:
        """Append a frame, doubling the capacity of the preallocated arrays when full."""
        n = self._count
        if n >= len(self._magnitudes) or self._magnitudes.shape[1] != len(magnitudes):  # full, or first
            capacity = max(64, 2 * len(self._magnitudes))
            self._magnitudes = grown(self._magnitudes[:n], (capacity, len(magnitudes)))
            self._sq_norms = grown(self._sq_norms[:n], (capacity,))
            self._frame_indices = grown(self._frame_indices[:n], (capacity,))
        self._magnitudes[n] = magnitudes
        self._sq_norms[n] = sq_norm
        self._frame_indices[n] = index
        self._signatures.append(signature)
        self._count = n + 1

    def finish(self) -> list[LoopHypothesis]:
        """Every hypothesis accepted online (this method decides per query)."""
        return list(self._accepted)


def grown(used: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """A new array of ``shape`` whose leading rows are a copy of ``used`` (rest uninitialised)."""
    out = np.empty(shape, dtype=used.dtype)
    if len(used):
        out[: len(used)] = used
    return out


def top_candidates(scores: np.ndarray, k: int) -> np.ndarray:
    """Positions of the ``k`` highest scores, best first, ties by position, shape (min(k, M),).

    The same as ``np.argsort(-scores, kind="stable")[:k]`` in linear time (a partition finds the
    k-th largest value, then only the scores at least that large are sorted).

    Parameters
    ----------
    scores : ndarray, shape (M,), no NaN
    k : int, >= 1
    """
    m = len(scores)
    if m <= k:
        return np.argsort(-scores, kind="stable")
    kth = np.partition(scores, m - k)[m - k]
    pool = np.flatnonzero(scores >= kth)  # every tie of the k-th value, in position order
    return pool[np.argsort(-scores[pool], kind="stable")[:k]]
