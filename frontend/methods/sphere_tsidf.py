"""Methods ``sphere-tsidf`` (Chapoulie, Rives & Filliat 2011, seed 002) and ``bovw-tfidf`` (its baseline).

Both share one bag-of-words stack (``frontend.bow``) and Angeli et al.'s Bayes filter
(``frontend.methods.bayes_filter``); they differ only in the place score. Per query frame:

1. SIFT keypoints and descriptors (OpenCV) on the grey image;
2. each keypoint lifted to a unit bearing with the frame's camera model (``bow.bearings``;
   pinhole frames through the assumed horizontal field of view ``fov_deg``);
3. a 24-ring feature-density histogram per feature (``bow.density``);
4. each descriptor quantised into the incremental codebook (radius 0.22 at unit norm; new words
   added, ``bow.codebook``);
5. the places sharing its words scored from the inverted index (``bow.scoring``): ts-idf
   (eqs. 4-6) for ``sphere-tsidf``, tf-idf (eq. 3) for ``bovw-tfidf``, ``idf`` alone ("SIFT
   only") as an option;
6. Angeli's filter over the places at least ``exclusion_window`` frames old: time evolution,
   likelihood of the normalised thresholded scores, posterior, then the local integral of
   sec. 3.3; the posterior (no-loop first) is exposed as ``distributions["posterior"]``;
7. candidates: the integrated peaks, best first; each is checked by RANSAC of the epipolar
   constraint on the bearings of mutual ratio-test SIFT matches (``bow.verification``, when
   ``verify``), and becomes a constraint: with ``metric`` and planar odometry, the metric pose
   of ``bow.metric_loop`` (below); otherwise the relative heading from the matched bearings,
   translation zero with the covariance of a place's radius (as ``fs``).

Metric constraint (``metric``, not in the paper): the place's features matched in the places
``baseline_frames`` before and after it (the same pass; their odometry baseline is metric and
short) are triangulated once per place and cached; the query's verified matches to triangulated
features locate it in the place's frame (RANSAC of a 2-point planar absolute pose on the sphere,
Gauss-Newton, covariance of the fit scaled by ``pose_covariance_scale``, its standard deviations
at least ``pose_min_translation_sigma`` and ``pose_min_heading_sigma``). The zero-translation
constraint is kept when the geometry is too weak: no planar odometry (Lip6 Outdoor), a baseline
under ``min_baseline``, fewer than ``pose_min_inliers`` located matches, or a fit whose
translation or heading is less certain than the place-radius constraint, or a query located
farther than ``max_metric_distance`` from the place. Scores and decisions
do not depend on it (``evidence["metric"]`` says which constraint a candidate carries).

Score of a candidate: its integrated posterior mass ``m``, in [0, 1]; with ``verify``
``(1 - w + w m) min(1, inliers / inlier_scale)`` (``w = mass_weight``): the geometric evidence
decides, the filter's mass breaks ties among verified peaks (Lip6: scored by ``m`` alone the
false alarms of perceptual aliasing reach ``m`` = 0.99, scored by inliers alone the ranking at
lower precision suffers; the figures are in ``docs/benchmarks/sphere_tsidf.md``). A candidate is
accepted when its score reaches ``min_posterior`` (and, with ``verify``, it has ``min_inliers``
inliers).

Deviations from the paper and why are listed in ``docs/benchmarks/sphere_tsidf.md`` with their
figures; in short: a geometric verification (the paper has none; a switch), a hierarchical k-means
tree as nearest-word index instead of a kd-tree (same answers within the measured agreement, cost
growing with log W), the no-loop likelihood ``mu / sigma + 1`` in place of Angeli's virtual image,
the metric loop pose (the paper's loops carry no metric constraint; a switch).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import cv2
import numpy as np

from loopgraph.frontend.bow.bearings import image_bearings
from loopgraph.frontend.bow.codebook import IncrementalCodebook, unit_descriptors
from loopgraph.frontend.bow.density import ring_histograms
from loopgraph.frontend.bow.inverted_index import InvertedIndex
from loopgraph.frontend.bow.metric_loop import MetricSettings, PlaceGeometry, ratio_matches
from loopgraph.frontend.bow.scoring import SCORINGS, place_scores
from loopgraph.frontend.bow.verification import epipolar_inliers, relative_heading
from loopgraph.frontend.bow.word_cells import CellIndex
from loopgraph.frontend.bow.word_tree import WordTree
from loopgraph.frontend.methods.bayes_filter import (
    bayes_update,
    gaussian_kernel,
    likelihood,
    local_integral,
    time_evolution,
)
from loopgraph.frontend.types import Frame, LoopDetection, LoopHypothesis

__all__ = ["SphereTsidfConfig", "BovwTfidfConfig", "SphereTsidfMethod", "BovwTfidfMethod", "word_index"]

WORD_INDEXES = ("tree", "cells")


@dataclass(frozen=True)
class SphereTsidfConfig:
    """Parameters of ``sphere-tsidf`` (and, with ``scoring = "tfidf"``, of ``bovw-tfidf``).

    Attributes
    ----------
    scoring : str
        ``"tsidf"`` (eqs. 4-6), ``"tfidf"`` (eq. 3) or ``"idf"`` (no density: "SIFT only").
    features : int
        Keep the SIFT keypoints of highest response, at most this many; 0 keeps all.
    fov_deg : float
        Horizontal field of view assumed for pinhole frames [deg] (Lip6 Outdoor ships none).
    word_radius : float
        Two unit-norm SIFT descriptors closer than this are one word (paper: 0.22).
    codebook_index : str
        Nearest-word index: ``"tree"`` (``bow.word_tree``, cost growing with log W) or ``"cells"``
        (``bow.word_cells``, the inverted file, cost growing with W).
    codebook_branching, codebook_leaf, codebook_beam, codebook_spill : int
        ``"tree"``: children of a split leaf, words per leaf before a split, leaves searched per
        query, leaves each word is stored in.
    codebook_cells, codebook_probes, codebook_train : int
        ``"cells"``: coarse cells, cells searched per query, words before fitting the cells.
    bins : int
        Rings of the density histograms over 0..180 deg (paper: 24, about 8 deg each).
    exclusion_window : int
        Places younger than this many frames are no candidates [frames]; 41 matches the
        scorer's "more than 40 frames back".
    sigma : float
        Std of the time-evolution Gaussian over neighbouring places [places].
    p_stay, p_loop : float
        ``p(no loop | no loop)`` and ``p(some loop | loop)`` of the time evolution (Angeli: 0.9).
    integral_floor : float
        Posterior above which consecutive places form one run of the local integral; the
        floor used is at least twice the uniform leak ``(1 - p_stay) / M``.
    min_posterior : float
        Accept a candidate whose score reaches this.
    verify : bool
        Check candidates by RANSAC of the epipolar constraint on matched bearings (not in the paper).
    verify_ratio : float
        Lowe's ratio test of the descriptor matches between query and candidate.
    verify_threshold_deg : float
        RANSAC inlier distance to the epipolar great circle [deg].
    min_inliers : int
        Inliers for a verified candidate (accepted only then).
    inlier_scale : int
        Inliers at which the verification factor of the score saturates (see the module docstring).
    mass_weight : float
        Weight of the integrated posterior in the verified score, in [0, 1].
    ransac_iterations : int
        RANSAC hypotheses per candidate.
    candidates : int
        Integrated peaks reported per query.
    translation_sigma, heading_sigma : float
        Std of the zero-translation loop constraint's translation [m] and heading [rad] (as ``fs``).
    metric : bool
        Give verified candidates a metric pose when the geometry allows (module docstring).
    baseline_frames : int
        Places before and after a place whose odometry baseline triangulates it [places].
    min_baseline : float
        Shortest odometry baseline used for triangulation [m].
    min_parallax_deg : float
        Least angle between the two rays of a triangulated point [deg].
    pose_threshold_deg : float
        Bearing error of a triangulated point (in both views) and of a located match [deg].
    pose_min_inliers : int
        Located matches needed for a metric pose.
    pose_iterations : int
        RANSAC samples of the pose.
    pose_sigma_floor_deg : float
        Least bearing error the pose covariance assumes [deg].
    pose_covariance_scale : float
        Factor on the fit's covariance: the points' own triangulation error is not in the fit.
        5 puts the median normalised squared error of the true loops at the 3-dof chi-square's
        median on the synthetic world's seed 10, not a scored seed (``scripts/measure_metric_loops.py``;
        figures in ``docs/benchmarks/sphere_tsidf.md``, metric loop constraints).
    pose_min_translation_sigma, pose_min_heading_sigma : float
        Floors of the metric constraint's standard deviations [m], [rad]: the staged back end
        judges loops first at the dead-reckoned guess (DCS), where a loop of a few millimetres'
        sigma is thousands of sigma off and drops out (a 250-frame run: 0 of 28 correct loops
        kept with the fit's covariance alone, 28 with these floors).
    max_metric_distance : float
        A located query farther than this from the place keeps the zero-translation constraint
        [m]: places 1.5 m apart are different places to the synthetic world's loop truth, and a
        metric pose lets the back end accept such a boundary pair (seed 0: 1.57 m apart, pose
        right within 0.06 m, scored false), which the zero-translation constraint rejects.
    """

    scoring: str = "tsidf"
    features: int = 0
    fov_deg: float = 60.0
    word_radius: float = 0.22
    codebook_index: str = "tree"
    codebook_branching: int = 8
    codebook_leaf: int = 256
    codebook_beam: int = 4
    codebook_spill: int = 3
    codebook_cells: int = 1024
    codebook_probes: int = 4
    codebook_train: int = 8192
    bins: int = 24
    exclusion_window: int = 41
    sigma: float = 2.0
    p_stay: float = 0.9
    p_loop: float = 0.9
    integral_floor: float = 1e-3
    min_posterior: float = 0.5
    verify: bool = True
    verify_ratio: float = 0.8
    verify_threshold_deg: float = 1.0
    min_inliers: int = 20
    inlier_scale: int = 60
    mass_weight: float = 0.5
    ransac_iterations: int = 100
    candidates: int = 5
    translation_sigma: float = 0.3
    heading_sigma: float = 0.05
    metric: bool = True
    baseline_frames: int = 2
    min_baseline: float = 0.2
    min_parallax_deg: float = 2.0
    pose_threshold_deg: float = 1.0
    pose_min_inliers: int = 8
    pose_iterations: int = 100
    pose_sigma_floor_deg: float = 0.1
    pose_covariance_scale: float = 5.0
    pose_min_translation_sigma: float = 0.05
    pose_min_heading_sigma: float = 0.01
    max_metric_distance: float = 1.0

    def __post_init__(self) -> None:
        checks = (
            (self.scoring in SCORINGS, f"scoring must be one of {SCORINGS}"),
            (self.features >= 0, "features must be >= 0"),
            (0.0 < self.fov_deg < 180.0, "fov_deg must be in (0, 180)"),
            (self.word_radius > 0, "word_radius must be > 0"),
            (self.codebook_index in WORD_INDEXES, f"codebook_index must be one of {WORD_INDEXES}"),
            (2 <= self.codebook_branching <= self.codebook_leaf
             and min(self.codebook_beam, self.codebook_spill) >= 1,
             "need 2 <= codebook_branching <= codebook_leaf, codebook_beam >= 1 and codebook_spill >= 1"),
            (1 <= self.codebook_probes <= self.codebook_cells <= self.codebook_train,
             "need 1 <= codebook_probes <= codebook_cells <= codebook_train"),
            (self.bins >= 1, "bins must be >= 1"),
            (self.exclusion_window >= 1, "exclusion_window must be >= 1"),
            (self.sigma > 0, "sigma must be > 0"),
            (0 < self.p_stay < 1 and 0 < self.p_loop < 1, "p_stay and p_loop must be in (0, 1)"),
            (0 <= self.integral_floor < 1, "integral_floor must be in [0, 1)"),
            (0 <= self.min_posterior <= 1, "min_posterior must be in [0, 1]"),
            (self.verify_threshold_deg > 0, "verify_threshold_deg must be > 0"),
            (0 < self.verify_ratio <= 1, "verify_ratio must be in (0, 1]"),
            (self.min_inliers >= 8 and self.inlier_scale >= 1, "min_inliers >= 8 and inlier_scale >= 1"),
            (0 <= self.mass_weight <= 1, "mass_weight must be in [0, 1]"),
            (self.ransac_iterations >= 1, "ransac_iterations must be >= 1"),
            (self.candidates >= 1, "candidates must be >= 1"),
            (self.translation_sigma > 0 and self.heading_sigma > 0,
             "translation_sigma and heading_sigma must be > 0"),
            (self.baseline_frames >= 1 and self.min_baseline >= 0,
             "baseline_frames >= 1 and min_baseline >= 0"),
            (self.min_parallax_deg >= 0 and self.pose_threshold_deg > 0,
             "min_parallax_deg >= 0 and pose_threshold_deg > 0"),
            (self.pose_min_inliers >= 3 and self.pose_iterations >= 1,
             "pose_min_inliers >= 3 and pose_iterations >= 1"),
            (self.pose_sigma_floor_deg > 0 and self.pose_covariance_scale > 0,
             "pose_sigma_floor_deg and pose_covariance_scale must be > 0"),
            (self.pose_min_translation_sigma >= 0 and self.pose_min_heading_sigma >= 0,
             "pose_min_translation_sigma and pose_min_heading_sigma must be >= 0"),
        )
        for ok, message in checks:
            if not ok:
                raise ValueError(f"{type(self).__name__}: {message}")


@dataclass(frozen=True)
class BovwTfidfConfig(SphereTsidfConfig):
    """Parameters of ``bovw-tfidf``: those of ``SphereTsidfConfig`` with the classical tf-idf."""

    scoring: str = "tfidf"


def word_index(config: SphereTsidfConfig) -> WordTree | CellIndex:
    """The empty nearest-word index of SIFT words the config asks for (seeded: deterministic)."""
    if config.codebook_index == "tree":
        c = config
        return WordTree(128, c.codebook_branching, c.codebook_leaf, c.codebook_beam, c.codebook_spill, seed=0)
    return CellIndex(128, config.codebook_cells, config.codebook_probes, config.codebook_train, seed=0)


def _grey(image: np.ndarray) -> np.ndarray:
    return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


class SphereTsidfMethod:
    """Spherical bag of words with density histograms and Angeli's filter; see the module docstring."""

    name: ClassVar[str] = "sphere-tsidf"
    Config: ClassVar[type] = SphereTsidfConfig

    def __init__(self, config: SphereTsidfConfig | None = None) -> None:
        self.config = config or self.Config()
        self._sift = cv2.SIFT_create(nfeatures=self.config.features)
        self._kernel = gaussian_kernel(self.config.sigma)
        self.reset()

    def reset(self) -> None:
        """Forget every place, word and posterior."""
        c = self.config
        self._codebook = IncrementalCodebook(c.word_radius, word_index(c))
        self._index = InvertedIndex(c.bins)
        self._frame_indices: list[int] = []
        self._posterior = np.ones(1)  # no place yet: "no loop" is certain
        self._accepted: list[LoopHypothesis] = []
        self._geometry = PlaceGeometry(MetricSettings.of(c))  # bearings, descriptors, odometry per place

    def _features(self, frame: Frame):
        """``(bearings (N, 3), descriptors (N, 128) float32)`` of the frame's SIFT keypoints."""
        keypoints, descriptors = self._sift.detectAndCompute(_grey(frame.image), None)
        if descriptors is None or not keypoints:
            return np.zeros((0, 3)), np.zeros((0, 128), np.float32)
        points = np.array([k.pt for k in keypoints], dtype=np.float64)
        return image_bearings(points, frame.image.shape, frame.camera, self.config.fov_deg), descriptors

    def _filter(self, scores: np.ndarray) -> np.ndarray:
        c = self.config
        prior = time_evolution(self._posterior, len(scores), self._kernel, c.p_stay, c.p_loop)
        self._posterior = bayes_update(prior, likelihood(scores))
        return self._posterior

    def _verify(self, unit: np.ndarray, bearings: np.ndarray, place: int, seed: int):
        """``(query rows, place rows, inliers, matches, heading)`` of the query against a stored place.

        Rows: the verified matches (every match without ``verify``; none with fewer than 2 inliers).

        Matches: mutual nearest SIFT descriptors passing Lowe's ratio test (``verify_ratio``),
        not shared words: at the paper's word radius a true revisit shares a median of 11 words
        with its place on Lip6 (10 % of them 2 or fewer), too few for a geometric test.
        """
        c = self.config
        qi, mi = ratio_matches(unit, self._geometry.unit(place), c.verify_ratio)
        matches = inliers = len(qi)
        bq, bm = bearings[qi], self._geometry.bearings[place][mi]
        if c.verify:
            mask = epipolar_inliers(bq, bm, c.verify_threshold_deg, c.ransac_iterations, seed)
            inliers = int(mask.sum())
            if inliers < 2:  # the heading of the fallback still comes from every match
                return qi[:0], mi[:0], inliers, matches, relative_heading(bq, bm)
            qi, mi, bq, bm = qi[mask], mi[mask], bq[mask], bm[mask]
        return qi, mi, inliers, matches, relative_heading(bq, bm)

    def _constraint(
        self, bearings: np.ndarray, qi: np.ndarray, mi: np.ndarray, place: int, heading: float, seed: int
    ) -> tuple[np.ndarray, np.ndarray, dict]:
        """``(T_match_query, information, evidence)`` of a candidate: metric pose or zero translation."""
        if not self.config.metric:
            return self._geometry.settings.fallback(heading)
        return self._geometry.constraint(place, bearings, qi, mi, heading, seed)

    def observe(self, frame: Frame) -> LoopDetection:
        """Score ``frame`` against the places older than the exclusion window, then insert it."""
        if frame.image is None:
            raise ValueError(f"method {self.name} needs an image, frame {frame.index} has none")
        if self._frame_indices and frame.index <= self._frame_indices[-1]:
            raise ValueError(f"method {self.name}: frame {frame.index} after frame {self._frame_indices[-1]}")
        c = self.config
        bearings, descriptors = self._features(frame)
        histograms = ring_histograms(bearings, c.bins)
        words, new = self._codebook.quantise(descriptors)
        unit = unit_descriptors(descriptors)
        index = self._index
        places = index.places
        scores = place_scores(
            c.scoring, index.postings(words[~new]), histograms[~new],
            index.document_frequency, np.asarray(index.place_sizes), places,
        )
        eligible = int(np.searchsorted(self._frame_indices, frame.index - c.exclusion_window, side="right"))
        posterior = self._filter(scores[:eligible])
        candidates: list[LoopHypothesis] = []
        if eligible:
            floor = max(c.integral_floor, 2.0 * (1.0 - c.p_stay) / eligible)
            peaks, masses = local_integral(posterior[1:], floor)
            top = zip(peaks[: c.candidates].tolist(), masses[: c.candidates].tolist(), strict=True)
            for place, mass in top:
                qi, mi, inliers, matches, heading = self._verify(unit, bearings, place, frame.index)
                score = min(mass, 1.0)
                if c.verify:
                    score = (1.0 - c.mass_weight + c.mass_weight * score) * min(1.0, inliers / c.inlier_scale)
                evidence = {"mass": mass, "posterior": float(posterior[1 + place]), "matches": float(matches),
                            "inliers": float(inliers), "dtheta": heading, "scores": float(scores[place])}
                T, information, more = self._constraint(bearings, qi, mi, place, heading, frame.index)
                candidates.append(LoopHypothesis(
                    frame.index, self._frame_indices[place], float(np.clip(score, 0.0, 1.0)), self.name,
                    {**evidence, **more}, T, information,
                ))
            candidates.sort(key=lambda h: -h.score)
        accepted = []
        if candidates and candidates[0].score >= c.min_posterior:
            best = candidates[0]
            if not c.verify or best.evidence["inliers"] >= c.min_inliers:
                accepted.append(best)
                self._accepted.append(best)
        index.add_place(words, histograms, bearings)
        # OpenCV's SIFT values are integers 0..255: uint8 holds them in a quarter of the memory
        self._geometry.add(index.place_bearings[-1], np.asarray(descriptors).astype(np.uint8), frame.odometry)
        self._frame_indices.append(frame.index)
        diagnostics = {
            "no_loop": float(posterior[0]), "features": float(len(words)), "new_words": float(new.sum()),
            "words": float(len(self._codebook)), "best_score": candidates[0].score if candidates else 0.0,
        }
        return LoopDetection(frame.index, tuple(candidates), tuple(accepted), diagnostics,
                             {"posterior": posterior} if eligible else {})

    def finish(self) -> list[LoopHypothesis]:
        """Every hypothesis accepted online (decisions are per query)."""
        return list(self._accepted)


class BovwTfidfMethod(SphereTsidfMethod):
    """The baseline: the same stack scored by the classical tf-idf (Angeli et al. 2008)."""

    name: ClassVar[str] = "bovw-tfidf"
    Config: ClassVar[type] = BovwTfidfConfig
