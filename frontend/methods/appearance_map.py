"""Methods ``appearance-map``, ``gist``, ``hog``: Payá et al.'s topological map decides the loops (seed 003).

Per query panorama: its description by the configured global-appearance descriptor (``fs``,
``gist`` or ``hog``, ``frontend.descriptors.global_appearance``), the distance of eq. 1 to every
earlier image (one matrix-vector product over the stored unit-norm vectors, kept in float32), then the paper's
four-step insertion into the incremental topological map (``frontend.appearance_map``). A loop
is detected when the image joins a node that is neither the current one nor one of its
neighbours (step 3). The accepted hypothesis pairs the query with the member of that node
closest in appearance among those seen on an *earlier visit* and at least ``exclusion_window``
frames before; its relative pose is the heading the descriptor recovers (FS from the phase, gist
and HOG by the circular column shift of their column profiles) and a zero translation with the
covariance of a place's radius, as method ``fs``.

``loops`` chooses what counts (a deviation from the paper by default, and why):

- ``"revisit"`` (default): every image that joins a node on a later visit than the one it
  belongs to, by step 3 *or* by steps 1-2 (the frames after a step-3 loop that continue along
  the old nodes). The paper's rule alone accepts one frame per revisit, since the following
  frames reach the old nodes through the neighbour links; a back end (and the shared method
  contract, which asks that every frame of a revisit is answered) needs the whole revisit.
- ``"paper"``: only step-3 joins.

Score of a hypothesis / candidate: ``1 - D^2 / 2``, the cosine similarity of the unit-norm
vectors (in [0, 1]; ``fs`` uses the same). Candidates (for precision-recall curves): the accepted
match first, then the ``candidates`` most similar frames before the exclusion window.

``min_similarity`` is ``Th_min`` of the paper in units of ``S = 1 / D``; its default per
descriptor (``DEFAULT_MIN_SIMILARITY``) was chosen on the synthetic world
(``docs/benchmarks/paya.md``). The descriptor assumes a 360-degree equirectangular panorama;
other frames (Lip6 Outdoor is pinhole) still run, with one warning per run.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from loopgraph.frontend.appearance_map import AppearanceMap, MapSnapshot
from loopgraph.frontend.descriptors.fourier_signature import squared_distances
from loopgraph.frontend.descriptors.global_appearance import DESCRIPTORS, Description, make_descriptor
from loopgraph.frontend.geometry import se2
from loopgraph.frontend.methods.base import warn_outside_panoramas
from loopgraph.frontend.methods.fourier_signature import grown, top_candidates
from loopgraph.frontend.types import Frame, LoopDetection, LoopHypothesis

__all__ = [
    "DEFAULT_MIN_SIMILARITY",
    "AppearanceMapConfig",
    "AppearanceMapMethod",
    "GistMapConfig",
    "GistMapMethod",
    "HogMapConfig",
    "HogMapMethod",
]

_log = logging.getLogger(__name__)

DEFAULT_MIN_SIMILARITY = {"fs": 1 / 0.10, "gist": 1 / 0.12, "hog": 1 / 0.10}
"""``Th_min`` per descriptor when none is given: of D_max in 0.08, 0.10, 0.12, 0.15, 0.20, the one
whose accepted loops were most precise on synthetic seed 0 (``docs/benchmarks/paya.md``); about the
distance of two frames 0.35 m apart (median 0.09 fs, 0.07 gist and hog)."""

LOOP_RULES = ("revisit", "paper")


@dataclass(frozen=True)
class AppearanceMapConfig:
    """Parameters of method ``appearance-map``.

    Attributes
    ----------
    descriptor : str
        ``"fs"``, ``"gist"`` or ``"hog"``.
    components : int or None
        The descriptor's number of components (fs: coefficients per row, gist: horizontal
        bands, hog: horizontal cells); None: its default.
    min_similarity : float or None
        ``Th_min`` [1 / distance]; None: ``DEFAULT_MIN_SIMILARITY[descriptor]``.
    loops : str
        ``"revisit"`` or ``"paper"`` (module docstring).
    exclusion_window : int
        A hypothesis' match is at least this many frames before the query [frames].
    candidates : int
        Scored candidates kept per query.
    min_sharpness : float
        Reject a loop whose heading peak is weaker than this (in [0, 1]; 0: never).
    translation_sigma, heading_sigma : float
        Standard deviations of the loop's translation [m] and heading [rad] (as method ``fs``).
    """

    descriptor: str = "fs"
    components: int | None = None
    min_similarity: float | None = None
    loops: str = "revisit"
    exclusion_window: int = 50
    candidates: int = 10
    min_sharpness: float = 0.0
    translation_sigma: float = 0.3
    heading_sigma: float = 0.05

    def __post_init__(self) -> None:
        if self.descriptor not in DESCRIPTORS:
            raise ValueError(f"descriptor must be one of {', '.join(DESCRIPTORS)}, got {self.descriptor!r}")
        make_descriptor(self.descriptor, self.components)  # validates components
        if self.min_similarity is not None and not self.min_similarity > 0:
            raise ValueError(f"min_similarity must be positive, got {self.min_similarity}")
        if self.loops not in LOOP_RULES:
            raise ValueError(f"loops must be one of {', '.join(LOOP_RULES)}, got {self.loops!r}")
        if self.exclusion_window < 1 or self.candidates < 1:
            raise ValueError("exclusion_window and candidates must be >= 1")
        if not 0.0 <= self.min_sharpness <= 1.0:
            raise ValueError(f"min_sharpness must be in [0, 1], got {self.min_sharpness}")
        if self.translation_sigma <= 0 or self.heading_sigma <= 0:
            raise ValueError("translation_sigma and heading_sigma must be positive")

    @property
    def threshold(self) -> float:
        """``Th_min`` in effect."""
        return DEFAULT_MIN_SIMILARITY[self.descriptor] if self.min_similarity is None else self.min_similarity


class AppearanceMapMethod:
    """Loop closure by the incremental topological map; see the module docstring."""

    name: ClassVar[str] = "appearance-map"
    cameras: ClassVar[tuple[str, ...]] = ("equirectangular",)  # global descriptors of a 360-degree view
    Config: ClassVar[type] = AppearanceMapConfig

    def __init__(self, config: AppearanceMapConfig | None = None) -> None:
        self.config = config or self.Config()
        self.descriptor = make_descriptor(self.config.descriptor, self.config.components)
        self.reset()

    def reset(self) -> None:
        """Forget every inserted frame and the map."""
        self.map = AppearanceMap(self.config.threshold)
        self._frames: list[int] = []
        self._vectors = np.empty((0, 0), dtype=np.float32)  # (capacity, D), rows [:count] in use
        self._descriptions: list[Description] = []
        self._accepted: list[LoopHypothesis] = []
        self._warned_camera = False

    def _information(self) -> np.ndarray:
        c = self.config
        return np.diag([c.translation_sigma**-2, c.translation_sigma**-2, c.heading_sigma**-2])

    def _check_frame(self, frame: Frame) -> None:
        if frame.image is None:
            raise ValueError(f"method {self.name} needs a panorama, frame {frame.index} has no image")
        if not self._warned_camera:
            self._warned_camera = warn_outside_panoramas(
                _log, self, frame, "its descriptor is not heading-invariant and its heading is meaningless"
            )

    def observe(self, frame: Frame) -> LoopDetection:
        """Insert ``frame`` into the map; a loop when it joins a node of an earlier visit."""
        self._check_frame(frame)
        c = self.config
        description = self.descriptor.describe(frame.image)
        vector = description.vector
        count = len(self._frames)
        if count and len(vector) != self._vectors.shape[1]:
            raise ValueError(
                f"frame {frame.index}: descriptor of {len(vector)} values, earlier frames "
                f"{self._vectors.shape[1]}; method {self.name} needs one image size"
            )
        stored = self._vectors[:count]
        # unit-norm vectors: |q|^2 = |d|^2 = 1; float32 storage halves the memory one query reads (the
        # matrix-vector product is the step's largest cost), at an error below 1e-6 in D
        if count:
            squared = squared_distances(vector.astype(np.float32), stored, np.ones(count, np.float32), 1.0)
            squared = squared.astype(np.float64)
        else:
            squared = np.empty(0)
        distances = np.sqrt(squared)
        insertion = self.map.insert(distances)
        frames = np.asarray(self._frames, dtype=np.int64)
        accepted = self._loop(frame, description, insertion, distances, frames)
        candidates = list(accepted)
        eligible = np.flatnonzero(frames <= frame.index - c.exclusion_window)
        if len(eligible):
            scores = np.clip(1.0 - squared[eligible] / 2.0, 0.0, 1.0)
            for rank, k in enumerate(top_candidates(scores, c.candidates)):
                slot = int(eligible[k])
                if accepted and int(frames[slot]) == accepted[0].match:
                    continue
                evidence = {"distance": float(distances[slot]), "rank": float(rank),
                            "node": float(self.map.node_of[slot])}  # fmt: skip
                candidates.append(
                    LoopHypothesis(frame.index, int(frames[slot]), float(scores[k]), self.name, evidence)
                )
        candidates = candidates[: c.candidates]
        self._store(frame.index, description)
        diagnostics = {"node": float(insertion.node), "step": float(insertion.step),
                       "nodes": float(len(self.map.nodes))}  # fmt: skip
        if candidates:
            diagnostics["best_score"] = candidates[0].score
        self._accepted.extend(accepted)
        return LoopDetection(frame.index, tuple(candidates), tuple(accepted), diagnostics)

    def _loop(self, frame, description, insertion, distances, frames) -> list[LoopHypothesis]:
        """The accepted hypothesis of this insertion, if it is a loop (module docstring)."""
        c = self.config
        if insertion.step == 4 or (c.loops == "paper" and insertion.step != 3):
            return []
        earlier = [m for m in self.map.earlier_visit_members(insertion.node)
                   if frames[m] <= frame.index - c.exclusion_window]  # fmt: skip
        if not earlier:
            return []
        slot = earlier[int(np.argmin(distances[earlier]))]
        dtheta, sharpness = self.descriptor.relative_heading(description, self._descriptions[slot])
        if sharpness < c.min_sharpness:
            return []
        distance = float(distances[slot])
        representative = self.map.nodes[insertion.node].representative  # may be the query itself
        evidence = {
            "distance": distance,
            "node": float(insertion.node),
            "step": float(insertion.step),
            "similarity": min(insertion.similarity, 1e12),
            "representative": float(frame.index if representative == len(frames) else frames[representative]),
            "dtheta": dtheta,
            "sharpness": sharpness,
        }
        score = float(np.clip(1.0 - distance**2 / 2.0, 0.0, 1.0))
        T = se2(0.0, 0.0, dtheta)
        return [
            LoopHypothesis(frame.index, int(frames[slot]), score, self.name, evidence, T, self._information())
        ]

    def _store(self, index: int, description: Description) -> None:
        """Append a frame, doubling the capacity of the vector matrix when full."""
        n, vector = len(self._frames), description.vector
        if n >= len(self._vectors) or self._vectors.shape[1] != len(vector):  # full, or first
            self._vectors = grown(self._vectors[:n], (max(64, 2 * len(self._vectors)), len(vector)))
        self._vectors[n] = vector
        self._frames.append(index)
        self._descriptions.append(description)

    def finish(self) -> list[LoopHypothesis]:
        """Every hypothesis accepted online."""
        return list(self._accepted)

    def appearance_map(self) -> MapSnapshot:
        """The topological map built so far, in frame indices."""
        return self.map.snapshot(np.asarray(self._frames, dtype=np.int64))


@dataclass(frozen=True)
class GistMapConfig(AppearanceMapConfig):
    """Parameters of method ``gist``: ``appearance-map`` with the Gist-Gabor descriptor."""

    descriptor: str = "gist"

    def __post_init__(self) -> None:
        if self.descriptor != "gist":
            raise ValueError(
                f"method gist uses descriptor gist, got {self.descriptor!r} (see appearance-map)"
            )
        super().__post_init__()


@dataclass(frozen=True)
class HogMapConfig(AppearanceMapConfig):
    """Parameters of method ``hog``: ``appearance-map`` with the HOG descriptor."""

    descriptor: str = "hog"

    def __post_init__(self) -> None:
        if self.descriptor != "hog":
            raise ValueError(f"method hog uses descriptor hog, got {self.descriptor!r} (see appearance-map)")
        super().__post_init__()


class GistMapMethod(AppearanceMapMethod):
    """``appearance-map`` with the Gist-Gabor descriptor."""

    name: ClassVar[str] = "gist"
    Config: ClassVar[type] = GistMapConfig


class HogMapMethod(AppearanceMapMethod):
    """``appearance-map`` with the HOG descriptor."""

    name: ClassVar[str] = "hog"
    Config: ClassVar[type] = HogMapConfig
