"""Plain data passed between the stages of loopgraph.

Frozen dataclasses holding numpy arrays; no gtsam or rerun object crosses a package boundary.
Poses are homogeneous matrices, ``(3, 3)`` for SE(2) and ``(4, 4)`` for SE(3), named
``T_<to>_<from>``. Shapes and dtypes are checked in ``__post_init__``.
"""

from __future__ import annotations

from collections.abc import Mapping
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

__all__ = [
    "CAMERA_MODELS",
    "Frame",
    "LaserScan",
    "LoopDetection",
    "LoopHypothesis",
    "Sequence",
    "Trajectory",
]

CAMERA_MODELS = ("pinhole", "equirectangular", "catadioptric")


def _check_pose(name: str, pose: np.ndarray | None, allow_none: bool = True) -> None:
    if pose is None:
        if not allow_none:
            raise ValueError(f"{name} is required")
        return
    if not isinstance(pose, np.ndarray) or pose.shape not in ((3, 3), (4, 4)):
        shape = getattr(pose, "shape", type(pose).__name__)
        raise ValueError(f"{name} must be a (3, 3) or (4, 4) pose matrix, got shape {shape}")
    if not np.all(np.isfinite(pose)):
        raise ValueError(f"{name} contains NaN or inf")


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.asarray(array)
    array.setflags(write=False)
    return array


@dataclass(frozen=True)
class LaserScan:
    """One planar laser scan.

    Attributes
    ----------
    ranges : ndarray, shape (B,), float64
        Range of each beam [m]; beams with no return hold ``max_range``.
    angles : ndarray, shape (B,), float64
        Beam angle in the sensor frame [rad], counter-clockwise from the x axis.
    max_range : float
        Maximum range of the sensor [m].
    """

    ranges: np.ndarray
    angles: np.ndarray
    max_range: float

    def __post_init__(self) -> None:
        ranges = np.asarray(self.ranges, dtype=np.float64)
        angles = np.asarray(self.angles, dtype=np.float64)
        if ranges.ndim != 1 or angles.shape != ranges.shape:
            raise ValueError(
                f"scan ranges and angles must be equal-length 1-D arrays, got {ranges.shape} "
                f"and {angles.shape}"
            )
        if not np.all(np.isfinite(ranges)) or not np.all(np.isfinite(angles)):
            raise ValueError("scan ranges or angles contain NaN or inf")
        if not (np.isfinite(self.max_range) and self.max_range > 0):
            raise ValueError(f"scan max_range must be positive, got {self.max_range}")
        object.__setattr__(self, "ranges", _readonly(ranges))
        object.__setattr__(self, "angles", _readonly(angles))
        object.__setattr__(self, "max_range", float(self.max_range))

    def points(self) -> np.ndarray:
        """Beam end points in the sensor frame, shape (B, 2) [m]."""
        return np.stack([self.ranges * np.cos(self.angles), self.ranges * np.sin(self.angles)], 1)


@dataclass(frozen=True)
class Frame:
    """One time step of a recorded run.

    Attributes
    ----------
    index : int
        Position of the frame in its sequence, from 0.
    stamp : float
        Time [s].
    image : ndarray or None, shape (H, W, 3) or (H, W), uint8
        Colour (RGB) or grey image.
    camera : str or None
        Camera model of ``image``: one of ``CAMERA_MODELS``.
    scan : LaserScan or None
        Planar laser scan.
    odometry : ndarray or None, shape (3, 3) or (4, 4)
        Odometry pose ``T_odom_body`` (drifts).
    ground_truth : ndarray or None, shape (3, 3) or (4, 4)
        Reference pose ``T_world_body``.
    """

    index: int
    stamp: float
    image: np.ndarray | None = None
    camera: str | None = None
    scan: LaserScan | None = None
    odometry: np.ndarray | None = None
    ground_truth: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.index < 0:
            raise ValueError(f"frame index must be >= 0, got {self.index}")
        if not np.isfinite(self.stamp):
            raise ValueError(f"frame {self.index}: stamp is not finite")
        if self.image is not None:
            image = self.image
            if not isinstance(image, np.ndarray) or image.dtype != np.uint8:
                raise ValueError(f"frame {self.index}: image must be a uint8 array")
            if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] != 3):
                raise ValueError(
                    f"frame {self.index}: image must be (H, W) or (H, W, 3), got {image.shape}"
                )
            if self.camera not in CAMERA_MODELS:
                raise ValueError(
                    f"frame {self.index}: camera must be one of {CAMERA_MODELS}, got {self.camera!r}"
                )
        _check_pose(f"frame {self.index} odometry", self.odometry)
        _check_pose(f"frame {self.index} ground_truth", self.ground_truth)


@dataclass(frozen=True)
class Sequence:
    """A dataset reader's product: an ordered run of frames.

    Attributes
    ----------
    name : str
        Human-readable name of the run.
    frames : sequence of Frame
        The frames in time order; may be lazy (images decoded on access).
    sensors : tuple of str
        Which of ``"image"``, ``"scan"``, ``"odometry"``, ``"ground_truth"`` every frame has.
    loop_truth : ndarray or None, shape (N, N), bool
        ``loop_truth[i, j]`` is True when frame i (the later query) revisits frame j < i.
    provenance : mapping
        Where the data came from (path, generator and seed, ...).
    """

    name: str
    frames: SequenceABC[Frame]
    sensors: tuple[str, ...] = ()
    loop_truth: np.ndarray | None = None
    provenance: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.loop_truth is not None:
            n = len(self.frames)
            truth = np.asarray(self.loop_truth, dtype=bool)
            if truth.shape != (n, n):
                raise ValueError(
                    f"sequence {self.name}: loop_truth must be ({n}, {n}), got {truth.shape}"
                )
            object.__setattr__(self, "loop_truth", _readonly(truth))
        object.__setattr__(self, "provenance", MappingProxyType(dict(self.provenance)))

    def __len__(self) -> int:
        return len(self.frames)


@dataclass(frozen=True)
class LoopHypothesis:
    """A proposed loop closure: frame ``query`` sees the place of an earlier frame ``match``.

    Attributes
    ----------
    query, match : int
        Frame indices, ``match < query``.
    score : float
        Confidence in [0, 1]; each method documents what it means.
    method : str
        Registered name of the method that proposed it.
    evidence : mapping of str to float
        Method-specific numbers (distance, masses, posterior, inliers, ...).
    T_match_query : ndarray or None, shape (3, 3) or (4, 4)
        Relative pose of the query body in the match body frame, when the method measures it.
    information : ndarray or None, shape (3, 3) or (6, 6)
        Information matrix of ``T_match_query`` in tangent coordinates (x, y, theta) or
        (rx, ry, rz, x, y, z) matching the back end's convention.
    """

    query: int
    match: int
    score: float
    method: str
    evidence: Mapping[str, float] = field(default_factory=dict)
    T_match_query: np.ndarray | None = None
    information: np.ndarray | None = None

    def __post_init__(self) -> None:
        if not (0 <= self.match < self.query):
            raise ValueError(f"loop hypothesis needs 0 <= match < query, got {self.match}, {self.query}")
        if not (np.isfinite(self.score) and 0.0 <= self.score <= 1.0):
            raise ValueError(f"loop hypothesis score must be in [0, 1], got {self.score}")
        _check_pose("loop hypothesis T_match_query", self.T_match_query)
        if self.information is not None:
            info = np.asarray(self.information, dtype=np.float64)
            dim = 3 if self.T_match_query is None or self.T_match_query.shape == (3, 3) else 6
            if info.shape != (dim, dim):
                raise ValueError(f"loop hypothesis information must be ({dim}, {dim}), got {info.shape}")
            object.__setattr__(self, "information", _readonly(info))
        object.__setattr__(self, "evidence", MappingProxyType(dict(self.evidence)))


@dataclass(frozen=True)
class LoopDetection:
    """What a method said about one query frame.

    Attributes
    ----------
    query : int
        The query frame index.
    candidates : tuple of LoopHypothesis
        Every scored candidate, best first (needed for precision-recall curves).
    accepted : tuple of LoopHypothesis
        The candidates the method accepts as loop closures.
    late_accepted : tuple of LoopHypothesis
        Loops this frame led the method to accept for *earlier* queries (``query`` < this one):
        ``laser-bayes`` decides them here when it tracks a revisit back from its first accepted
        loop, or when this frame's match confirms an earlier one it had held back. They reach the
        back end through ``finish`` like every other loop; a consumer of the online answers (the
        fusion, its calibration) reads them here.
    diagnostics : mapping of str to float
        Per-query numbers worth plotting (posterior mass, best distance, ...).
    distributions : mapping of str to ndarray, shape (K,), float64
        Per-query probability vectors over the method's states worth inspecting whole (a Bayes
        filter's posterior over places, ...); empty when the method has none.
    """

    query: int
    candidates: tuple[LoopHypothesis, ...] = ()
    accepted: tuple[LoopHypothesis, ...] = ()
    diagnostics: Mapping[str, float] = field(default_factory=dict)
    distributions: Mapping[str, np.ndarray] = field(default_factory=dict)
    late_accepted: tuple[LoopHypothesis, ...] = ()

    def __post_init__(self) -> None:
        for hyp in (*self.candidates, *self.accepted):
            if hyp.query != self.query:
                raise ValueError(f"detection for query {self.query} holds a hypothesis for {hyp.query}")
        for hyp in self.late_accepted:
            if hyp.query >= self.query:
                raise ValueError(
                    f"detection for query {self.query} has a late loop for query {hyp.query}, not an earlier"
                )
        object.__setattr__(self, "candidates", tuple(self.candidates))
        object.__setattr__(self, "accepted", tuple(self.accepted))
        object.__setattr__(self, "late_accepted", tuple(self.late_accepted))
        object.__setattr__(self, "diagnostics", MappingProxyType(dict(self.diagnostics)))
        vectors = {}
        for name, values in self.distributions.items():
            v = np.asarray(values, dtype=np.float64)
            if v.ndim != 1:
                raise ValueError(f"distribution {name!r} of query {self.query} must be 1-D, not {v.shape}")
            vectors[name] = v
        object.__setattr__(self, "distributions", MappingProxyType(vectors))

    @property
    def decided(self) -> tuple[LoopHypothesis, ...]:
        """Every loop this frame led the method to accept: its own (``accepted``), then the
        ``late_accepted`` ones for earlier queries."""
        return (*self.accepted, *self.late_accepted)


@dataclass(frozen=True)
class Trajectory:
    """Time-stamped poses.

    Attributes
    ----------
    stamps : ndarray, shape (N,), float64
        Strictly increasing times [s].
    poses : ndarray, shape (N, 4, 4), float64
        ``T_world_body`` per stamp.
    """

    stamps: np.ndarray
    poses: np.ndarray

    def __post_init__(self) -> None:
        stamps = np.asarray(self.stamps, dtype=np.float64)
        poses = np.asarray(self.poses, dtype=np.float64)
        if stamps.ndim != 1 or poses.shape != (len(stamps), 4, 4):
            raise ValueError(
                f"trajectory needs stamps (N,) and poses (N, 4, 4), got {stamps.shape} and {poses.shape}"
            )
        if not (np.all(np.isfinite(stamps)) and np.all(np.isfinite(poses))):
            raise ValueError("trajectory contains NaN or inf")
        if np.any(np.diff(stamps) <= 0):
            raise ValueError("trajectory stamps must be strictly increasing")
        object.__setattr__(self, "stamps", _readonly(stamps))
        object.__setattr__(self, "poses", _readonly(poses))

    def __len__(self) -> int:
        return len(self.stamps)

    @property
    def positions(self) -> np.ndarray:
        """Translations, shape (N, 3) [m]."""
        return self.poses[:, :3, 3]
