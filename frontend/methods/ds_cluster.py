"""Method ``ds-cluster``: image clustering and Dempster-Shafer evidence collection (Goedemé et al., seed 000).

Batch method, decisions in ``finish``, following the paper's section 3:

- 3.2: SIFT features per image and the visual distance ``d_V`` of eq. 4 with the global angular
  alignment (``frontend.descriptors.visual_distance``).
- 3.3: complete-linkage agglomerative clustering of all images on ``d_V``
  (``scipy.cluster.hierarchy``), cut at ``cluster_distance``.
- 3.4: each cluster split into subclusters of images linked along the exploration path (members
  at most ``max_path_gap`` frames apart); a prototype per subcluster, its medoid on ``d_V``; one
  loop-closing hypothesis per pair of subclusters of one cluster (query = the later prototype).
- 3.5-3.6: the similarity of eq. 6, initial masses with ``ignorance`` on ``Theta``, evidence from
  every hypothesis within ``d_th`` (eqs. 5, 7; ``frontend.evidence.neighbours``), and acceptance
  when the support ``Spt(H)`` reaches ``support_threshold``.

Measuring ``d_V`` for all pairs is the paper's cost, quadratic in the images. Here each frame, on
``observe``, is measured against the ``path_window`` frames before it (a place's own images) and
against the ``shortlist`` earlier frames that share most of its SIFT words by tf-idf
(``frontend.bow.shortlist``: ``bovw-tfidf``'s codebook over the features eq. 4 matches anyway;
``shortlist_index = "fs"``, the Fourier Signature, is the cheaper index of earlier versions); an
unmeasured pair counts as infinitely far, so complete linkage never puts it in one cluster.
``shortlist = 0`` measures every pair, as the paper. ``observe`` also answers each query from
these measurements (candidates outside the ``exclusion_window``, the nearest accepted when within
``cluster_distance``), a provisional answer that ``finish`` replaces.

A hypothesis becomes a relative-pose constraint. With ``metric`` and planar odometry it is the
metric pose of ``frontend.bow.metric_loop``, as ``sphere-tsidf``'s (the earlier frame
triangulated against the frames two before and after it, the query located from its mutual
ratio-test SIFT matches to those points; ``sphere-tsidf``'s parameters); otherwise, or when that
geometry is too weak, as ``fs``'s: heading from the angular alignment of the two images,
translation zero with a place-radius covariance. Online, only each query's best candidate gets
the metric pose (the one accepted, and the one a fusion reads), and in ``finish`` only the
accepted hypotheses (the loops); the others keep the fallback.
Scores and decisions do not depend on it.

Score of a hypothesis: its support after evidence collection (``finish``); of a per-query
candidate: the similarity ``s_V = 1 / (1 + d_V / similarity_scale)``.

The model needs 360-degree panoramas (``cameras``), as the paper's omnidirectional camera gives:
only there is a feature's column its bearing, so that the global angular alignment is a rotation
of the robot. On other frames the method still runs, warns once, and its alignment is a
horizontal shift; ``fusion`` does not run it there (on Lip6 Outdoor's pinhole frames, as a member
of ``appearance+ds-cluster`` calibrated on the synthetic panoramas, it took ``appearance``'s R@100P
from 96.4 % to 88.7 %, ``docs/benchmarks/fusion.md``).

Deviations from the paper, and why:

- Eq. 6 divides the prototypes' similarity by the standard deviation of the intra-subcluster
  similarities, which is not bounded by 1 and so is not a mass; here it is divided by the mean
  similarity of the two subclusters' members to their prototypes (1 for a singleton) and
  clipped to [0, 1]: a hypothesis whose prototypes are as alike as the images of one place gets
  1. The paper does not say how ``s_V`` derives from ``d_V``; ``1 / (1 + d_V / scale)`` is this
  project's choice.
- SIFT only; the paper adds vertical column segments.
- Hypotheses closer in time than ``exclusion_window`` frames are not formed (the same visit).
- The shortlist above (the paper measures every pair). Against all pairs (``scripts/bench_ds.py
  --shortlists``, ``docs/benchmarks/ds.md`` section 2), 60 frames by their words lose no accepted
  hypothesis on the whole synthetic world (692 frames) nor on Lip6 Outdoor (1063); the Fourier
  Signature's 40, the default before, lost 19 of 103 on the synthetic world (it held on its first
  300 frames, where it was chosen) and 10 of 103 on Lip6's pinhole frames, which it does not model.
- The metric loop pose above (the paper's loops carry no metric constraint): on revisits driven
  0.5-0.8 m to the side, the zero-translation constraint is off by as much (seed 0, as a member
  of ``appearance+ds-cluster``: 12 loops handed over more than 0.5 m off, none false by place).
- Odometry as a second source of evidence (``odometry_drift``), combined after the neighbours
  by Yager's rule (by Dempster's, neighbours agreeing on ``H`` would normalise its ``notH``
  away). Images alone cannot reject the synthetic world's twin places: they are exact copies,
  so their hypotheses look as alike as true revisits and have as many neighbours. Seed 0,
  ``shortlist = 10``: images only, 101 of 103 twin hypotheses accepted (and 79 of 106 correct
  ones); with odometry and Yager for everything, 0 twins but 29 correct; with odometry by Yager
  after Dempster's neighbours, 0 of 103 twins, 76 of 106 correct. With the Fourier Signature's
  40 (the shortlist before; ``docs/benchmarks/ds.md``): images only 77 of 78 twins and 84 of 109
  correct, with odometry 0 twins and 71 correct.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from scipy.cluster.hierarchy import fcluster, linkage

from loopgraph.frontend.bow.bearings import image_bearings
from loopgraph.frontend.bow.metric_loop import MetricSettings, PlaceGeometry
from loopgraph.frontend.bow.shortlist import WordShortlist
from loopgraph.frontend.descriptors.fourier_signature import fourier_signature, signature_magnitudes
from loopgraph.frontend.descriptors.visual_distance import (
    Features,
    VisualDistance,
    sift_features,
    visual_distance,
)
from loopgraph.frontend.evidence.ds_filter import mass_columns
from loopgraph.frontend.evidence.neighbours import RULES, collect_evidence
from loopgraph.frontend.evidence.odometry import odometry_mass, path_lengths
from loopgraph.frontend.methods.base import warn_outside_panoramas
from loopgraph.frontend.methods.sphere_tsidf import SphereTsidfConfig, word_index
from loopgraph.frontend.types import Frame, LoopDetection, LoopHypothesis

__all__ = ["DsClusterConfig", "DsClusterMethod", "subclusters", "medoid"]

_log = logging.getLogger(__name__)
SHORTLIST_INDEXES = ("fs", "words")
_FAR = 1e9  # d_V of an unmeasured or unmatched pair: never joins a cluster under complete linkage


@dataclass(frozen=True)
class DsClusterConfig:
    """Parameters of method ``ds-cluster``.

    Attributes
    ----------
    max_features : int
        SIFT keypoints kept per image.
    ratio : float
        Lowe's ratio test threshold of the matching.
    min_matches : int
        Fewer matches give an infinite ``d_V``.
    shortlist : int
        Earlier frames measured per query, the nearest by ``shortlist_index``; 0 measures all
        (paper). 60 by words loses no hypothesis accepted with all pairs on the synthetic world
        or Lip6 Outdoor, 40 lost 2 of 103 on the synthetic world (``scripts/bench_ds.py``).
    shortlist_index : {"fs", "words"}
        How the shortlist ranks earlier frames: ``fs``, cosine of Fourier Signature magnitudes
        (a global descriptor of a panorama); ``words``, tf-idf over a codebook of the SIFT
        features eq. 4 matches anyway (``frontend.bow.shortlist``, ``bovw-tfidf``'s words).
    fs_components, fs_rows : int
        Fourier Signature of the shortlist: DFT coefficients per row, rows after resizing.
    path_window : int
        Frames just before the query that are always measured [frames].
    exclusion_window : int
        Frames closer in time are never a loop [frames].
    cluster_distance : float
        Cut of the complete-linkage dendrogram on ``d_V``.
    max_path_gap : int
        Cluster members at most this many frames apart along the path share a subcluster.
    similarity_scale : float
        ``s_V = 1 / (1 + d_V / similarity_scale)``.
    ignorance : float
        Initial ignorance of a hypothesis (paper: 0.25).
    d_th : float
        Eq. 5's threshold on ``d_H`` [frames].
    support_threshold : float
        Accept a hypothesis whose support reaches this.
    rule : {"dempster", "yager"}
        Combination rule of the neighbours' evidence (paper: Dempster's).
    odometry_drift, odometry_min_sigma : float
        Odometry evidence against a hypothesis (``frontend.evidence.odometry``), combined last by
        Yager's rule: allowance per metre driven [m/m] and its floor [m]; ``odometry_drift = 0``
        or frames without odometry leave it out (images only, as the paper).
    candidates : int
        Scored candidates kept per query.
    translation_sigma, heading_sigma : float
        Loop constraint standard deviations [m], [rad] (translation: a place's radius) without a
        metric pose.
    metric : bool
        Give hypotheses a metric pose where the geometry allows (module docstring; the other
        parameters of ``frontend.bow.metric_loop.MetricSettings`` are ``sphere-tsidf``'s).
    """

    max_features: int = 500
    ratio: float = 0.8
    min_matches: int = 8
    shortlist: int = 60
    shortlist_index: str = "words"
    fs_components: int = 16
    fs_rows: int | None = 16
    path_window: int = 5
    exclusion_window: int = 50
    cluster_distance: float = 3.0
    max_path_gap: int = 3
    similarity_scale: float = 2.0
    ignorance: float = 0.25
    d_th: float = 20.0
    support_threshold: float = 0.9
    rule: str = "dempster"
    odometry_drift: float = 0.15
    odometry_min_sigma: float = 1.0
    candidates: int = 10
    translation_sigma: float = 0.3
    heading_sigma: float = 0.05
    metric: bool = True

    def __post_init__(self) -> None:
        if self.max_features < 2 or self.min_matches < 1 or self.shortlist < 0 or self.candidates < 1:
            raise ValueError("max_features >= 2, min_matches >= 1, shortlist >= 0 and candidates >= 1")
        if not 0.0 < self.ratio <= 1.0:
            raise ValueError(f"ratio must be in (0, 1], got {self.ratio}")
        if self.path_window < 1 or self.exclusion_window < 1 or self.max_path_gap < 1:
            raise ValueError("path_window, exclusion_window and max_path_gap must be >= 1")
        if self.cluster_distance <= 0 or self.similarity_scale <= 0 or self.d_th <= 0:
            raise ValueError("cluster_distance, similarity_scale and d_th must be positive")
        if not (0.0 <= self.ignorance <= 1.0 and 0.0 <= self.support_threshold <= 1.0):
            raise ValueError("ignorance and support_threshold must be in [0, 1]")
        if self.odometry_drift < 0 or self.odometry_min_sigma <= 0:
            raise ValueError("odometry_drift must be >= 0 and odometry_min_sigma > 0")
        if self.rule not in RULES:
            raise ValueError(f"rule must be one of {', '.join(RULES)}, got {self.rule!r}")
        if self.shortlist_index not in SHORTLIST_INDEXES:
            raise ValueError(
                f"shortlist_index must be one of {', '.join(SHORTLIST_INDEXES)}, got {self.shortlist_index!r}"
            )
        if self.translation_sigma <= 0 or self.heading_sigma <= 0:
            raise ValueError("translation_sigma and heading_sigma must be positive")


def subclusters(members: np.ndarray, max_gap: int) -> list[np.ndarray]:
    """Split sorted frame indices where consecutive members are more than ``max_gap`` apart.

    Parameters
    ----------
    members : ndarray, shape (M,), int, sorted
    """
    members = np.asarray(members)
    cuts = np.flatnonzero(np.diff(members) > max_gap) + 1
    return np.split(members, cuts)


def medoid(distances: np.ndarray) -> int:
    """Position of the member with the smallest summed distance to the others (ties: the first).

    Parameters
    ----------
    distances : ndarray, shape (M, M)
        Symmetric, zero diagonal.
    """
    return int(np.argmin(np.asarray(distances).sum(axis=1)))


class DsClusterMethod:
    """Clustering and Dempster-Shafer evidence on SIFT visual distances; see the module docstring."""

    name: ClassVar[str] = "ds-cluster"
    cameras: ClassVar[tuple[str, ...]] = ("equirectangular",)  # a column is a bearing (eq. 4's alignment)
    Config: ClassVar[type] = DsClusterConfig

    def __init__(self, config: DsClusterConfig | None = None) -> None:
        self.config = config or DsClusterConfig()
        self.reset()

    def reset(self) -> None:
        """Forget every frame and decision."""
        self._indices: list[int] = []
        self._features: list[Features] = []
        self._signatures: list[np.ndarray] = []  # (D,) unit-norm FS magnitudes per frame (index "fs")
        self._words: WordShortlist | None = None  # the word index (index "words")
        if self.config.shortlist and self.config.shortlist_index == "words":
            words = SphereTsidfConfig()  # bovw-tfidf's codebook settings
            self._words = WordShortlist(words.word_radius, word_index(words))
        self._odometry: list[np.ndarray | None] = []  # (2,) odometry position per frame [m]
        c = self.config
        settings = MetricSettings.of(SphereTsidfConfig())  # sphere-tsidf's, with this method's fallback
        sigmas = {"translation_sigma": c.translation_sigma, "heading_sigma": c.heading_sigma}
        self._geometry = PlaceGeometry(dataclasses.replace(settings, **sigmas))
        self._measured: dict[tuple[int, int], VisualDistance] = {}  # (later slot, earlier slot)
        self._measured_from: list[list[int]] = []  # per slot: the earlier slots it was measured against
        self.hypotheses: list[LoopHypothesis] = []  # every batch hypothesis of the last finish
        self.accepted: np.ndarray = np.zeros(0, dtype=bool)
        self.pairs_measured = 0
        self._warned_camera = False

    def _similarity(self, distance: float) -> float:
        return 1.0 / (1.0 + distance / self.config.similarity_scale)

    def _constraint(
        self, slot: int, other: int, heading: float, located: bool
    ) -> tuple[np.ndarray, np.ndarray, dict]:
        """``(T_match_query, information, evidence)`` of the pair (later slot, earlier slot): the
        metric pose when ``located`` and ``metric``, else the zero-translation fallback."""
        if not (located and self.config.metric):
            return self._geometry.settings.fallback(heading)
        return self._geometry.pair_constraint(slot, other, heading, self._indices[slot])

    def _shortlist(self, frame: Frame, features: Features, slot: int) -> np.ndarray:
        """Earlier slots to measure: the path window and the nearest by ``shortlist_index``,
        whose index then holds the frame (only the index in use is computed)."""
        c = self.config
        if c.shortlist == 0:
            return np.arange(slot)
        n_older = max(0, slot - c.path_window)
        if self._words is not None:
            best = self._words.rank_and_insert(features.descriptors, c.shortlist, n_older)
        else:
            magnitudes = signature_magnitudes(fourier_signature(frame.image, c.fs_components, c.fs_rows))
            self._signatures.append(magnitudes)
            if n_older <= c.shortlist:
                return np.arange(slot)
            scores = np.asarray(self._signatures[:n_older]) @ magnitudes  # cosine of unit-norm magnitudes
            best = np.sort(np.argpartition(-scores, c.shortlist - 1)[: c.shortlist])
        return np.concatenate([best, np.arange(n_older, slot)])

    def observe(self, frame: Frame) -> LoopDetection:
        """Measure ``frame`` against its shortlist, answer provisionally, then insert it."""
        if frame.image is None:
            raise ValueError(f"method ds-cluster needs an image, frame {frame.index} has none")
        if not self._warned_camera:
            self._warned_camera = warn_outside_panoramas(
                _log, self, frame, "its angular alignment is a shift, not a rotation", "eq. 4's alignment"
            )
        c = self.config
        features = sift_features(frame.image, c.max_features)
        slot = len(self._indices)
        shortlist = [int(other) for other in self._shortlist(frame, features, slot)]
        for other in shortlist:
            vd = visual_distance(features, self._features[other], c.ratio, c.min_matches)
            self._measured[(slot, other)] = vd
        self.pairs_measured += len(shortlist)
        self._measured_from.append(shortlist)
        self._indices.append(frame.index)
        self._features.append(features)
        self._odometry.append(None if frame.odometry is None else np.asarray(frame.odometry)[:2, -1].copy())
        if frame.camera in self.cameras:
            bearings = image_bearings(features.points, frame.image.shape, frame.camera, 0.0)
            self._geometry.add(bearings, features.descriptors, frame.odometry)
        else:  # no bearings from a column: the zero-translation constraint only
            self._geometry.add(np.full((len(features), 3), np.nan), features.descriptors, None)
        return self._answer(frame.index, slot)

    def _answer(self, index: int, slot: int) -> LoopDetection:
        c = self.config
        found = [
            (self._measured[(slot, other)].distance, other)
            for other in self._measured_from[slot]
            if self._indices[other] <= index - c.exclusion_window
            and np.isfinite(self._measured[(slot, other)].distance)
        ]
        found.sort()
        candidates = []
        for rank, (distance, other) in enumerate(found[: c.candidates]):
            vd = self._measured[(slot, other)]
            evidence = {"distance": distance, "rank": float(rank), "matches": float(vd.matches)}
            # a pose for the best only: the one accepted and the one a fusion reads (source_hypotheses)
            T, information, more = self._constraint(slot, other, vd.alignment, located=rank == 0)
            candidates.append(
                LoopHypothesis(index, self._indices[other], self._similarity(distance), self.name,
                               {**evidence, **more}, T, information)  # fmt: skip
            )
        accepted = tuple(candidates[:1]) if candidates and found[0][0] <= c.cluster_distance else ()
        diagnostics = {"best_distance": found[0][0]} if found else {}
        return LoopDetection(index, tuple(candidates), accepted, diagnostics)

    def distance_matrix(self) -> np.ndarray:
        """``d_V`` between every pair of inserted frames, shape (N, N); unmeasured pairs ``_FAR``."""
        n = len(self._indices)
        d = np.full((n, n), _FAR)
        np.fill_diagonal(d, 0.0)
        for (a, b), vd in self._measured.items():
            value = min(vd.distance, _FAR)
            d[a, b] = d[b, a] = value
        return d

    def _clusters(self, d: np.ndarray) -> list[np.ndarray]:
        """Complete-linkage clusters cut at ``cluster_distance``, each its sorted slots."""
        n = len(d)
        if n < 2:
            return [np.arange(n)] if n else []
        tree = linkage(d[np.triu_indices(n, 1)], method="complete")
        labels = fcluster(tree, t=self.config.cluster_distance, criterion="distance")
        return [np.flatnonzero(labels == k) for k in np.unique(labels)]

    def _place_similarity(self, d: np.ndarray, members: np.ndarray, prototype: int) -> float:
        """Mean similarity of a subcluster's members to its prototype (1 for a singleton)."""
        others = members[members != prototype]
        if not len(others):
            return 1.0
        return float(np.mean([self._similarity(d[prototype, m]) for m in others]))

    def _odometry_masses(self, raw) -> list | None:
        """Odometry evidence per hypothesis, or None (turned off, or a frame without odometry)."""
        c = self.config
        if c.odometry_drift == 0 or any(p is None for p in self._odometry):
            return None
        xy = np.asarray(self._odometry)
        driven = path_lengths(xy)
        return [
            odometry_mass(float(np.linalg.norm(xy[q] - xy[m])), float(driven[q] - driven[m]),
                          c.odometry_drift, c.odometry_min_sigma)  # fmt: skip
            for q, m, _, _ in raw
        ]

    def finish(self) -> list[LoopHypothesis]:
        """Cluster, form the hypotheses, collect evidence; the accepted ones, by query then match."""
        c = self.config
        d = self.distance_matrix()
        raw: list[tuple[int, int, float, float]] = []  # (later slot, earlier slot, s_V eq. 6, d_V)
        for cluster in self._clusters(d):
            groups = subclusters(cluster, c.max_path_gap)
            protos = [int(g[medoid(d[np.ix_(g, g)])]) for g in groups]
            place = [self._place_similarity(d, g, p) for g, p in zip(groups, protos, strict=True)]
            for a in range(len(groups)):
                for b in range(a + 1, len(groups)):
                    later, earlier = max(protos[a], protos[b]), min(protos[a], protos[b])
                    if self._indices[later] - self._indices[earlier] < c.exclusion_window:
                        continue
                    reference = 0.5 * (place[a] + place[b])
                    s = min(1.0, self._similarity(d[later, earlier]) / reference)
                    raw.append((later, earlier, s, float(d[later, earlier])))
        raw.sort()
        self.hypotheses, self.accepted = [], np.zeros(len(raw), dtype=bool)
        if not raw:
            return []
        pairs = np.array([(self._indices[q], self._indices[m]) for q, m, _, _ in raw])
        sims = np.array([r[2] for r in raw])
        odometry = self._odometry_masses(raw)
        evidence = collect_evidence(pairs, sims, c.ignorance, c.d_th, c.rule, independent=odometry)
        for k, ((q, m, s, dist), ev) in enumerate(zip(raw, evidence, strict=True)):
            vd = self._measured.get((q, m))
            heading = vd.alignment if vd is not None else 0.0
            extra = {"distance": dist, "similarity": s, "neighbours": float(ev.neighbours)}
            extra.update(mass_columns(ev))
            score = float(min(max(ev.support, 0.0), 1.0))
            self.accepted[k] = ev.support >= c.support_threshold
            # a pose for the loops the back end gets only (for every hypothesis: +61 ms a frame at 10k)
            T, information, more = self._constraint(q, m, heading, located=bool(self.accepted[k]))
            self.hypotheses.append(
                LoopHypothesis(self._indices[q], self._indices[m], score, self.name, {**extra, **more},
                               T, information)  # fmt: skip
            )
        return [h for h, ok in zip(self.hypotheses, self.accepted, strict=True) if ok]
