"""Methods ``appearance`` and ``fusion``: loop-closure methods side by side, their evidence fused.

``fusion`` runs its member methods (``methods``) on every frame, then decides in ``finish`` with
``frontend.evidence.fusion.fuse_sources``: each member's hypothesis per query (the one it
accepted, at that frame or later for it, else its best candidate), its score calibrated to a
belief (the shipped table of ``frontend.evidence.calibration``, fitted on the synthetic world's
seeds 10-12), the member's measured ignorance, neighbour evidence and the odometry cycle test
within the member, Dempster's rule across members for hypotheses within ``tolerance`` frames, the
odometry source last (Yager).
With odometry the calibration's ``odometry`` variant is used, else its ``images`` one.
Hypotheses whose fused support reaches ``threshold`` go to the back end; every fused hypothesis,
kept or not, is in ``fused`` after ``finish``.

``appearance`` is the design card's front end: ``fusion`` of ``sphere-tsidf`` alone, i.e. the
spherical ts-idf bag of words proposes, its Bayes filter's integrated posterior (times the
inlier ratio of its geometric check) scores, and the Dempster-Shafer evidence of neighbours and
odometry decides. In a member list, ``appearance`` stands for its proposer ``sphere-tsidf``
(the DS stage is the fusion's own): ``appearance+laser-bayes`` fuses ``sphere-tsidf`` and
``laser-bayes``.

Every member's candidates younger than the largest exclusion window of the members that run on
the frame are dropped, so that all members answer about the same pairs (a member that does not
run does not widen it: on Lip6 ``fs``'s 50 frames would replace ``sphere-tsidf``'s 41, measured
0.5 point of R@100P lost for nothing). A member whose model does not hold for a frame's camera
(``methods.base.models_frame``: ``fs``, ``ds-cluster`` and the Payá descriptors need 360-degree
panoramas) is not run on that frame and gives no evidence there, with one warning per member: its
calibration was fitted where its model holds (on Lip6 Outdoor's pinhole frames ``appearance+fs``
fell from ``appearance``'s 96.5 % R@100P to 82.1 % with ``fs`` voting).

Odometry is used when every frame carries a planar one (``(3, 3)``); otherwise (Lip6 Outdoor:
images only) the evidence is the images' alone. Members run with their default configuration.

Online (``observe``), each member's candidates are reported with their calibrated belief as the
score (the raw score in ``evidence["raw_score"]``), those a member accepted first, and the members'
own decisions are reported
as provisional accepts (the best one by calibrated belief). The decisions that reach the back end
are ``finish``'s: they need the neighbours that come later.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from loopgraph.frontend.evidence.calibration import VARIANTS, Calibration, calibration_for
from loopgraph.frontend.evidence.ds_filter import DsFilterConfig, consistent_subset
from loopgraph.frontend.evidence.fusion import FusedHypothesis, fuse_sources, group_loops, source_hypotheses
from loopgraph.frontend.evidence.neighbours import RULES
from loopgraph.frontend.methods.base import models_frame
from loopgraph.frontend.types import Frame, LoopDetection, LoopHypothesis

__all__ = [
    "FusionConfig", "AppearanceConfig", "FusionMethod", "AppearanceMethod",
    "member_name",
]  # fmt: skip

_log = logging.getLogger(__name__)

ALIASES = {"appearance": "sphere-tsidf"}  # a member name standing for the method that proposes for it
NOT_MEMBERS = ("fusion",)  # no fusion inside a fusion


def member_name(name: str) -> str:
    """The method a member name runs (``appearance`` -> ``sphere-tsidf``)."""
    return ALIASES.get(name, name)


@dataclass(frozen=True)
class FusionConfig:
    """Parameters of ``fusion`` (the ``[method]`` table; ``name = "fusion"``).

    Attributes
    ----------
    methods : tuple of str
        Member methods, registered names (``appearance`` for ``sphere-tsidf``); each at least once.
    tolerance : int
        Hypotheses of different members with ``|q - q'| + |m - m'| <= tolerance`` [frames] are
        one hypothesis (fused by Dempster's rule).
    threshold : float in [0, 1]
        A fused hypothesis reaches the back end when its support is at least this (the DS
        filter's 0.9).
    d_th : float
        Eq. 5's neighbour distance within a member [frames] (``DsFilterConfig.d_th``).
    rule : {"dempster", "yager"}
        Rule combining a member's neighbours.
    source_rule : {"dempster", "yager"}
        Rule combining the members' evidence for one group (``fuse_groups``).
    odometry_drift, odometry_min_sigma : float
        The odometry source (``DsFilterConfig``); ``odometry_drift = 0`` turns odometry off.
    cycle_tolerance : float or None
        The cycle test of neighbours [m] (``DsFilterConfig``); None: every neighbour agrees.
    calibration : str
        A calibration TOML (``scripts/calibrate_methods.py`` writes one); empty: the shipped table.
    group_selection : bool
        Of two mutually inconsistent groups of decided hypotheses keep the larger
        (``DsFilterConfig.group_selection``).
    member_loops : bool
        A decided group also hands over the loops of its other query frames whose member is sure
        on its own (``frontend.evidence.fusion.group_loops``); False (the default): its
        representative only. Off because on the training seeds 10-12 it raised loop recall
        (equal or higher in all 15 cells of five compositions) but cost the compositions with
        ``fs`` 0.6-8.9 mm of ATE, whose extra loops carry zero translation
        (``docs/benchmarks/fusion.md``, "Late loops").
    """

    methods: tuple[str, ...] = ("appearance", "fs")
    tolerance: int = 10
    threshold: float = 0.9
    d_th: float = 20.0
    rule: str = "dempster"
    source_rule: str = "dempster"
    odometry_drift: float = 0.15
    odometry_min_sigma: float = 1.0
    cycle_tolerance: float | None = 0.75
    calibration: str = ""
    group_selection: bool = True
    member_loops: bool = False

    def __post_init__(self) -> None:
        from loopgraph.frontend.methods import REGISTRY

        methods = tuple(self.methods) if not isinstance(self.methods, str) else (self.methods,)
        object.__setattr__(self, "methods", methods)
        unknown = [m for m in methods if m in NOT_MEMBERS or member_name(m) not in REGISTRY]
        if not methods or unknown:
            got = ", got " + ", ".join(map(repr, unknown)) if unknown else ""
            raise ValueError(f"methods must list registered methods other than {', '.join(NOT_MEMBERS)}{got}")
        members = [member_name(m) for m in methods]
        if len(set(members)) != len(members):
            raise ValueError(f"methods lists a method twice: {', '.join(methods)}")
        if isinstance(self.tolerance, bool) or not isinstance(self.tolerance, int) or self.tolerance < 0:
            raise ValueError(f"tolerance must be an integer >= 0 [frames], got {self.tolerance!r}")
        if not 0.0 <= self.threshold <= 1.0:
            raise ValueError(f"threshold must be in [0, 1], got {self.threshold}")
        for key in ("rule", "source_rule"):
            if getattr(self, key) not in RULES:
                raise ValueError(f"{key} must be one of {', '.join(RULES)}, got {getattr(self, key)!r}")
        self.evidence_config()  # the DS parameters' own checks

    @property
    def exclusion_window(self) -> int:
        """The largest exclusion window of the members [frames]: no candidate is younger.

        On a frame some members do not model, the window is the largest of those that run.
        """
        return max(self.member_windows.values())

    @property
    def member_windows(self) -> dict[str, int]:
        """Each member's exclusion window [frames], by the method it runs (members run with defaults)."""
        from loopgraph.frontend.methods import method_class

        return {member_name(m): method_class(member_name(m)).Config().exclusion_window for m in self.methods}

    def evidence_config(self) -> DsFilterConfig:
        """The DS filter parameters the fusion reads (its ``ignorance`` is each member's measured one)."""
        return DsFilterConfig(
            d_th=self.d_th, threshold=self.threshold, rule=self.rule, odometry_drift=self.odometry_drift,
            odometry_min_sigma=self.odometry_min_sigma, cycle_tolerance=self.cycle_tolerance,
            group_selection=self.group_selection,
        )  # fmt: skip


@dataclass(frozen=True)
class AppearanceConfig(FusionConfig):
    """Parameters of ``appearance``: those of ``FusionConfig`` with ``sphere-tsidf`` the only member."""

    methods: tuple[str, ...] = ("sphere-tsidf",)


def _planar_odometry(poses: list) -> np.ndarray | None:
    """The run's odometry as (N, 3, 3) when every frame has a planar one, else None (images only)."""
    if not poses or any(p is None or np.shape(p) != (3, 3) for p in poses):
        return None
    return np.asarray(poses, dtype=np.float64)


def _outside_window(detection: LoopDetection, window: int) -> LoopDetection:
    """``detection`` without the candidates (and decisions) younger than ``window`` frames."""

    def old_enough(h: LoopHypothesis) -> bool:
        return h.match <= h.query - window

    names = ("candidates", "accepted", "late_accepted")
    fields = {name: getattr(detection, name) for name in names}
    if all(old_enough(h) for hyps in fields.values() for h in hyps):
        return detection
    return dataclasses.replace(
        detection, **{name: tuple(h for h in hyps if old_enough(h)) for name, hyps in fields.items()}
    )


class FusionMethod:
    """Member methods side by side, decided by fused Dempster-Shafer evidence; see the module docstring."""

    name: ClassVar[str] = "fusion"
    Config: ClassVar[type] = FusionConfig

    def __init__(self, config: FusionConfig | None = None) -> None:
        from loopgraph.frontend.methods import make_method

        self.config = config or self.Config()
        self.members = {member_name(m): make_method(member_name(m)) for m in self.config.methods}
        self._windows = self.config.member_windows
        self.calibrations: dict[str, dict[str, Calibration]] = {
            v: {m: calibration_for(m, v, self.config.calibration or None) for m in self.members}
            for v in VARIANTS
        }
        self.reset()

    def reset(self) -> None:
        """Forget every frame, member state and decision."""
        for member in self.members.values():
            member.reset()
        self._detections: dict[str, list[LoopDetection]] = {m: [] for m in self.members}
        self._odometry: list = []
        self.fused: list[FusedHypothesis] = []
        # seconds: each member's per observe, then its finish; "fusion": the fusion's own finish
        self.timing: dict[str, list[float]] = {m: [] for m in self.members}
        self.timing["fusion"] = []
        self._silenced: set[str] = set()  # members warned about a camera they do not model

    def _rescored(self, name: str, detection: LoopDetection, variant: str) -> list[LoopHypothesis]:
        """The member's candidates with their calibrated belief as score."""
        if not detection.candidates:
            return []
        accepted = {(h.query, h.match) for h in detection.accepted}
        flags = np.array([(h.query, h.match) in accepted for h in detection.candidates])
        scores = [h.score for h in detection.candidates]
        beliefs = self.calibrations[variant][name].belief(scores, flags)
        return [
            dataclasses.replace(
                h, score=float(b), evidence={**h.evidence, "raw_score": h.score, "member_accepted": float(f)}
            )
            for h, b, f in zip(detection.candidates, beliefs, flags, strict=True)
        ]

    def observe(self, frame: Frame) -> LoopDetection:
        """Every member observes ``frame``; its candidates come back calibrated (module docstring)."""
        candidates: list[LoopHypothesis] = []
        diagnostics: dict[str, float] = {}
        distributions: dict[str, np.ndarray] = {}
        single = len(self.members) == 1
        variant = "odometry" if _planar_odometry([frame.odometry]) is not None else "images"
        running = {name for name, member in self.members.items() if models_frame(member, frame)}
        window = max((self._windows[name] for name in running), default=0)
        for name, member in self.members.items():
            tick = time.perf_counter()
            if name in running:
                detection = _outside_window(member.observe(frame), window)
            else:
                detection = LoopDetection(frame.index)
                if name not in self._silenced:
                    self._silenced.add(name)
                    _log.warning(
                        "fusion: member %s does not model %s frames (from frame %d): no evidence from it",
                        name, frame.camera, frame.index,
                    )  # fmt: skip
            self.timing[name].append(time.perf_counter() - tick)
            self._detections[name].append(detection)
            candidates.extend(self._rescored(name, detection, variant))
            prefix = "" if single else f"{name}/"
            diagnostics.update({prefix + k: v for k, v in detection.diagnostics.items()})
            distributions.update({prefix + k: v for k, v in detection.distributions.items()})
        self._odometry.append(frame.odometry)
        # a member's own decision first, then calibrated belief: a candidate its method turned down
        # does not outrank one it accepted
        candidates.sort(key=lambda h: (-h.evidence["member_accepted"], -h.score))
        provisional = [h for h in candidates if h.evidence["member_accepted"]]
        return LoopDetection(
            frame.index, tuple(candidates), tuple(provisional[:1]), diagnostics, distributions
        )

    def finish(self) -> list[LoopHypothesis]:
        """Fuse the members' evidence; the hypotheses whose support reaches ``threshold``, by query."""
        hypotheses, accepted = {}, {}
        for name, member in self.members.items():
            tick = time.perf_counter()
            member.finish()  # a batch member's decision (ds-cluster's clustering) is its own cost
            self.timing[name].append(time.perf_counter() - tick)
            hypotheses[name], accepted[name] = source_hypotheses(self._detections[name])
        tick = time.perf_counter()
        c = self.config
        odometry = _planar_odometry(self._odometry)
        calibrations = self.calibrations["images" if odometry is None else "odometry"]
        evidence = c.evidence_config()
        self.fused = fuse_sources(
            hypotheses, accepted, calibrations, evidence, c.tolerance, self.name, odometry, c.source_rule
        )
        decided = [f for f in self.fused if f.hypothesis.score >= c.threshold]
        decided = [f for f in decided if f.hypothesis.T_match_query is not None]
        kept, seen = [], set()
        for f in decided:  # best support first: a pair two groups hand over keeps the better one
            for h in group_loops(f, hypotheses, c.threshold) if c.member_loops else [f.hypothesis]:
                if (h.query, h.match) not in seen:
                    seen.add((h.query, h.match))
                    kept.append(h)
        survives = consistent_subset(kept, odometry, evidence)
        kept = [h for h, ok in zip(kept, survives, strict=True) if ok]
        self.timing["fusion"].append(time.perf_counter() - tick)
        return sorted(kept, key=lambda h: (h.query, h.match))


class AppearanceMethod(FusionMethod):
    """The card's front end: ``sphere-tsidf`` proposes and scores, DS evidence decides."""

    name: ClassVar[str] = "appearance"
    Config: ClassVar[type] = AppearanceConfig
