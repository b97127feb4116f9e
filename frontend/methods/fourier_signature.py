"""Method ``fs``: Fourier Signature retrieval with heading from phase (Payá et al., seed 003).

Per query panorama: its Fourier Signature (``frontend.descriptors.fourier_signature``), the
distance of eq. 1 to every earlier frame outside a temporal exclusion window, the nearest
neighbour accepted when it is close enough, and the relative heading from the phase of the
matched rows. A hypothesis then becomes a relative-pose constraint: heading from appearance,
translation zero with the covariance of a place's radius (a global descriptor says "same place",
not where in it).

Score: ``1 - D^2 / 2`` where ``D`` is eq. 1's distance between unit-norm magnitude vectors,
i.e. their cosine similarity, in [0, 1] because magnitudes are non-negative. It ranks
candidates exactly as eq. 1's similarity ``S = 1 / D`` does.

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

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from loopgraph.frontend.descriptors.fourier_signature import (
    fourier_signature,
    relative_heading,
    signature_distance,
    signature_magnitudes,
)
from loopgraph.frontend.geometry import se2
from loopgraph.frontend.types import Frame, LoopDetection, LoopHypothesis

__all__ = ["FourierSignatureConfig", "FourierSignatureMethod"]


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
        Accept the nearest neighbour when its score (cosine similarity) is at least this.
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
    Config: ClassVar[type] = FourierSignatureConfig

    def __init__(self, config: FourierSignatureConfig | None = None) -> None:
        self.config = config or FourierSignatureConfig()
        self.reset()

    def reset(self) -> None:
        """Forget every inserted frame."""
        self._indices: list[int] = []
        self._signatures: list[np.ndarray] = []
        self._magnitudes = np.empty((0, 0))  # (capacity, D), rows [:len(_indices)] in use
        self._accepted: list[LoopHypothesis] = []

    def _information(self) -> np.ndarray:
        c = self.config
        return np.diag([c.translation_sigma**-2, c.translation_sigma**-2, c.heading_sigma**-2])

    def observe(self, frame: Frame) -> LoopDetection:
        """Score ``frame`` against the frames before the exclusion window, then insert it."""
        if frame.image is None:
            raise ValueError(f"method fs needs a panorama, frame {frame.index} has no image")
        c = self.config
        signature = fourier_signature(frame.image, c.components, c.rows)
        magnitudes = signature_magnitudes(signature, c.normalize)
        candidates: list[LoopHypothesis] = []
        accepted: list[LoopHypothesis] = []
        diagnostics: dict[str, float] = {}
        eligible = np.flatnonzero(np.asarray(self._indices, dtype=int) <= frame.index - c.exclusion_window)
        if len(eligible):
            distances = signature_distance(magnitudes, self._magnitudes[eligible])
            scores = np.clip(1.0 - distances**2 / 2.0, 0.0, 1.0)
            order = np.argsort(-scores, kind="stable")[: c.candidates]
            for rank, k in enumerate(order):
                slot = eligible[k]
                evidence = {"distance": float(distances[k]), "rank": float(rank)}
                T = info = None
                if rank == 0:
                    dtheta, sharpness = relative_heading(signature, self._signatures[slot])
                    evidence.update(dtheta=dtheta, sharpness=sharpness)
                    T, info = se2(0.0, 0.0, dtheta), self._information()
                hyp = LoopHypothesis(
                    frame.index, self._indices[slot], float(scores[k]), self.name, evidence, T, info
                )
                candidates.append(hyp)
            best = candidates[0]
            diagnostics = {"best_score": best.score, "best_distance": best.evidence["distance"]}
            if best.score >= c.min_score and best.evidence["sharpness"] >= c.min_sharpness:
                accepted.append(best)
                self._accepted.append(best)
        self._indices.append(frame.index)
        self._signatures.append(signature)
        self._store(magnitudes)
        return LoopDetection(frame.index, tuple(candidates), tuple(accepted), diagnostics)

    def _store(self, magnitudes: np.ndarray) -> None:
        """Append a row to the magnitude matrix, doubling its capacity when full."""
        n = len(self._indices) - 1
        if n >= len(self._magnitudes) or self._magnitudes.shape[1] != len(magnitudes):
            grown = np.empty((max(64, 2 * len(self._magnitudes)), len(magnitudes)))
            if n:
                grown[:n] = self._magnitudes[:n]
            self._magnitudes = grown
        self._magnitudes[n] = magnitudes

    def finish(self) -> list[LoopHypothesis]:
        """Every hypothesis accepted online (this method decides per query)."""
        return list(self._accepted)
