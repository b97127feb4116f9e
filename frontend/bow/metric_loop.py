"""Metric pose of a loop between stored frames, or the zero-translation constraint when too weak.

A stored frame (a *place*) is triangulated once against the frames ``baseline_frames`` before
and after it in the same pass, whose odometry baseline is metric and short
(``relative_pose.place_points``); a query's matches to its triangulated features locate the
query in the place's frame (``relative_pose.locate``). The constraint falls back to the
relative heading with zero translation and the covariance of a place's radius when the
geometry is too weak: no planar odometry, a baseline under ``min_baseline``, fewer than
``pose_min_inliers`` located matches, a fit less certain than the fallback, or a query located
farther than ``max_metric_distance`` from the place.

``sphere-tsidf`` and ``ds-cluster`` share this; each keeps the same-named parameters in its own
config (``MetricSettings.of``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from loopgraph.frontend.bow.codebook import unit_descriptors
from loopgraph.frontend.bow.relative_pose import locate, place_points
from loopgraph.frontend.geometry import relative, se2

__all__ = ["MetricSettings", "PlaceGeometry", "ratio_matches"]


def ratio_matches(a: np.ndarray, b: np.ndarray, ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """Mutual nearest neighbours of unit descriptors passing the ratio test.

    Parameters
    ----------
    a, b : ndarray, shape (N, D) and (M, D)
        Unit-norm descriptors.
    ratio : float
        Lowe's ratio of the nearest to the second nearest distance.

    Returns
    -------
    rows_a, rows_b : ndarray, shape (K,), int
    """
    if len(a) < 2 or len(b) < 2:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    sim = a @ b.T
    top2 = np.argpartition(-sim, 1, axis=1)[:, :2]
    rows = np.arange(len(a))
    s1, s2 = sim[rows, top2[:, 0]], sim[rows, top2[:, 1]]
    swap = s2 > s1
    best = np.where(swap, top2[:, 1], top2[:, 0])
    s1, s2 = np.maximum(s1, s2), np.minimum(s1, s2)
    d1, d2 = np.sqrt(np.maximum(2 - 2 * s1, 0)), np.sqrt(np.maximum(2 - 2 * s2, 0))
    mutual = np.argmax(sim, axis=0)[best] == rows
    keep = (d1 < ratio * d2) & mutual
    return rows[keep], best[keep]


@dataclass(frozen=True)
class MetricSettings:
    """Parameters of the metric loop pose (documented, with their defaults, in ``SphereTsidfConfig``).

    Attributes
    ----------
    baseline_frames : int
        Places before and after a place whose odometry baseline triangulates it [places].
    min_baseline : float
        Shortest odometry baseline used for triangulation [m].
    verify_ratio : float
        Ratio test of the matches between a place and its neighbours.
    min_parallax_deg, pose_threshold_deg : float
        Least ray angle of a triangulated point; inlier bearing error of points and pose [deg].
    pose_min_inliers, pose_iterations : int
        Located matches needed for a pose; RANSAC samples.
    pose_sigma_floor_deg, pose_covariance_scale : float
        Least bearing error of the fit's covariance [deg]; factor on that covariance.
    pose_min_translation_sigma, pose_min_heading_sigma : float
        Floors of the metric constraint's standard deviations [m], [rad].
    max_metric_distance : float
        A query located farther from the place keeps the fallback [m].
    translation_sigma, heading_sigma : float
        The fallback's standard deviations [m], [rad]; a fit less certain keeps the fallback.
    """

    baseline_frames: int
    min_baseline: float
    verify_ratio: float
    min_parallax_deg: float
    pose_threshold_deg: float
    pose_min_inliers: int
    pose_iterations: int
    pose_sigma_floor_deg: float
    pose_covariance_scale: float
    pose_min_translation_sigma: float
    pose_min_heading_sigma: float
    max_metric_distance: float
    translation_sigma: float
    heading_sigma: float

    @classmethod
    def of(cls, config) -> MetricSettings:
        """The settings from a method config that has fields of the same names."""
        return cls(**{f.name: getattr(config, f.name) for f in fields(cls)})

    def fallback_information(self) -> np.ndarray:
        """Information of the zero-translation constraint, shape (3, 3) [1/m^2, 1/rad^2]."""
        return np.diag([self.translation_sigma**-2, self.translation_sigma**-2, self.heading_sigma**-2])

    def fallback(self, heading: float) -> tuple[np.ndarray, np.ndarray, dict]:
        """``(T, information, evidence)`` of the zero-translation constraint with ``heading`` [rad]."""
        return se2(0.0, 0.0, heading), self.fallback_information(), {"metric": 0.0}


class PlaceGeometry:
    """The stored frames' bearings, descriptors and planar odometry, and their triangulated points.

    Parameters
    ----------
    settings : MetricSettings
    """

    def __init__(self, settings: MetricSettings) -> None:
        self.settings = settings
        self.bearings: list[np.ndarray] = []  # per place, (N, 3) unit bearings in its body frame
        self.descriptors: list[np.ndarray] = []  # per place, (N, 128) SIFT, integer values
        self._odometry: list[np.ndarray | None] = []  # per place, planar T_odom_body or None
        self._points: dict[int, np.ndarray] = {}  # place -> (N, 3) points, NaN: none; final only

    def __len__(self) -> int:
        return len(self.bearings)

    def add(self, bearings: np.ndarray, descriptors: np.ndarray, odometry) -> None:
        """Store a place: bearings (N, 3), SIFT descriptors (N, 128) and its odometry pose or None.

        The arrays are kept as given, not copied (a method that holds them already shares them;
        OpenCV's SIFT values are integers 0..255, so uint8 holds them exactly); odometry is kept
        only when planar (an SE(2) matrix, shape (3, 3)).
        """
        self.bearings.append(bearings)
        self.descriptors.append(np.asarray(descriptors))
        planar = odometry is not None and np.shape(odometry) == (3, 3)
        self._odometry.append(np.asarray(odometry, dtype=np.float64) if planar else None)

    def unit(self, place: int) -> np.ndarray:
        """Unit-norm descriptors of a place, shape (N, 128)."""
        return unit_descriptors(self.descriptors[place])

    def triangulated(self) -> dict[int, np.ndarray]:
        """The places triangulated so far (final ones only), each its points (N, 3), NaN: none."""
        return dict(self._points)

    def points(self, place: int) -> np.ndarray | None:
        """The place's features triangulated against its neighbours, shape (N, 3) (NaN: none);
        None without odometry. Cached once both neighbours are stored."""
        if place in self._points:
            return self._points[place]
        s = self.settings
        odometry = self._odometry
        if odometry[place] is None:
            return None
        bearings = self.bearings[place]
        unit = self.unit(place)
        views = []
        for other in (place - s.baseline_frames, place + s.baseline_frames):
            if not 0 <= other < len(odometry) or odometry[other] is None:
                continue
            T = relative(odometry[place], odometry[other])
            if np.hypot(T[0, 2], T[1, 2]) < s.min_baseline:
                continue
            rows, cols = ratio_matches(unit, self.unit(other), s.verify_ratio)
            views.append((rows, bearings[rows], self.bearings[other][cols], T))
        points = place_points(len(bearings), views, s.min_parallax_deg, s.pose_threshold_deg)
        if place + s.baseline_frames < len(odometry):  # both neighbours seen: final
            self._points[place] = points
        return points

    def constraint(
        self, place: int, bearings: np.ndarray, qi: np.ndarray, mi: np.ndarray, heading: float, seed: int
    ) -> tuple[np.ndarray, np.ndarray, dict]:
        """``(T_place_query, information, evidence)`` of a query matched to a stored place.

        Parameters
        ----------
        place : int
            The stored place.
        bearings : ndarray, shape (N, 3)
            The query's unit bearings.
        qi, mi : ndarray, shape (K,), int
            Matched rows of the query's and the place's features.
        heading : float
            The fallback's relative heading [rad].
        seed : int
            Seed of the pose's RANSAC.

        Returns
        -------
        T : ndarray, shape (3, 3)
            SE(2) pose of the query in the place [m, rad].
        information : ndarray, shape (3, 3)
        evidence : dict
            ``metric`` 1.0 with ``located`` and ``pose_rms_deg``, or ``metric`` 0.0 (the fallback).
        """
        s = self.settings
        fallback = s.fallback(heading)
        points = self.points(place) if len(qi) >= s.pose_min_inliers else None
        if points is None:
            return fallback
        known = np.isfinite(points[mi, 0])
        if known.sum() < s.pose_min_inliers:
            return fallback
        pose = locate(points[mi[known]], bearings[qi[known]], s.pose_threshold_deg, s.pose_iterations, seed,
                      s.pose_min_inliers, s.pose_sigma_floor_deg)  # fmt: skip
        if pose is None:
            return fallback
        covariance = s.pose_covariance_scale * pose.covariance
        sigma = np.sqrt(np.diag(covariance))
        if max(sigma[0], sigma[1]) > s.translation_sigma or sigma[2] > s.heading_sigma:
            return fallback
        if np.hypot(*pose.T_place_query[:2, 2]) > s.max_metric_distance:
            return fallback
        floor = np.array([s.pose_min_translation_sigma] * 2 + [s.pose_min_heading_sigma]) ** 2
        covariance = covariance + np.diag(np.maximum(floor - np.diag(covariance), 0.0))  # stays PD
        evidence = {"metric": 1.0, "located": float(pose.inliers.sum()), "pose_rms_deg": pose.rms_deg}
        return pose.T_place_query, np.linalg.inv(covariance), evidence

    def pair_constraint(
        self, query: int, place: int, heading: float, seed: int
    ) -> tuple[np.ndarray, np.ndarray, dict]:
        """``constraint`` of one stored place against an earlier one, from their mutual ratio-test
        matches (no matching where the earlier place has no odometry: the fallback)."""
        if self._odometry[place] is None:
            return self.settings.fallback(heading)
        qi, mi = ratio_matches(self.unit(query), self.unit(place), self.settings.verify_ratio)
        return self.constraint(place, self.bearings[query], qi, mi, heading, seed)
