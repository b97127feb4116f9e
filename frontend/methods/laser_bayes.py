"""Method ``laser-bayes``: Chen & Wang's appearance-based topological Bayesian inference (seed 001).

Per scan (``observe``), following the paper's sections:

- Section 3: the scan's ranges are compressed by a 3-level db1 wavelet; a new submap starts on a
  heading change or a dissimilarity peak of successive compressed scans; submaps are cut into
  fixed-length topological nodes (``frontend.laser.segmentation``).
- Section 4: every scan joins the running scatter of the PCA map space (eqs. 1-2), recomputed
  exactly when a submap starts; the scan's eigenframe (eqs. 3-4); the Gaussian submap models
  (eqs. 6-8) and the observation likelihood of eq. 9 over the *mapped* submaps, i.e. the frames
  older than ``exclusion_window`` (``frontend.laser.pca_space``, ``frontend.laser.submap_model``).
- Section 5: when the best likelihood reaches ``trigger_likelihood`` (a possible loop by the
  nearest-neighbour criterion, section 6.5) the two-level Markov inference is initialised and then
  run on every following scan: shift model with ``gamma`` over submaps (eqs. 17-18, 22),
  odometry motion model over nodes (eqs. 16, 19-21), combined by eq. 13
  (``frontend.laser.markov``). A loop is decided only after ``confirm_frames`` scans of this
  sequence, when the node posterior's maximum is at least ``min_posterior``; an inference whose
  best submap keeps failing the appearance test (likelihood below ``conflict_likelihood`` for
  ``conflict_frames`` scans, the "conflict" of Fig. 28) reports the hypothesis false and stops.
- Metric constraint (not in the paper): the query scan is aligned by point-to-line ICP
  (``frontend.scan_matching``; no pose estimate is used, as in the paper: the runs start at zero
  translation and the rotations ``icp_start_degrees``) to the ``icp_candidates`` scans nearest in
  the map space of the matched node; when none aligns, the next nodes in posterior order are
  tried, up to ``icp_nodes``. The first node that aligns gives ``T_match_query`` and its
  information; a loop whose alignment fails (not converged, inlier fraction, RMSE, translation or
  degeneracy out of bounds, odometry or sequence inconsistent) is not accepted. A confirmed
  revisit may then be followed by tracking (``track_window``, see the deviations).

Score of a candidate: the posterior probability of its topological node (eq. 13), in [0, 1].
That is not a belief that the loop is right (below 0.01 for most verified loops), so each loop
also states the ICP inlier fraction as ``evidence["belief"]``, which the DS filter reads by
default (``frontend.evidence.ds_filter.BELIEF_KEY``). Candidates are the ``candidates`` nodes of
highest posterior, each represented by its frame nearest to the query in the map space. The
posteriors over submaps and nodes are exposed by ``posterior()`` and recorded per scan in
``history`` (``record_posteriors``).

Deviations from the paper and why are listed in ``docs/benchmarks/laser_bayes.md`` ("Deviations
from the paper") with their figures; in short: eq. 7 read as a variance; the Bayes update in log
space with ``epsilon`` of uniform mixing; the mapped set is every scan older than
``exclusion_window``; the PCA from running sums (exact); thresholds the paper does not give are
this project's; ranges clipped at ``range_clip``; ICP from several starts on the ``icp_nodes``
most probable nodes; gates the paper does not have (odometry consistency with a heading-bias
correction, degeneracy, sequence consistency, uniqueness); partners and tracking of a confirmed
revisit (forward, back, onto local submaps); decisions per scan, online, where the paper decides
after the whole sequence. Revisits driven the other way are not matched.
"""

from __future__ import annotations

import dataclasses
import time
from typing import ClassVar

import numpy as np

from loopgraph.frontend.evidence.ds_filter import BELIEF_KEY
from loopgraph.frontend.geometry import se3_to_se2
from loopgraph.frontend.laser.alignment import tracked_alignment, verify_groups
from loopgraph.frontend.laser.config import LaserBayesConfig
from loopgraph.frontend.laser.local_submap import IcpTargets
from loopgraph.frontend.laser.markov import Inference, entropy, inference_step
from loopgraph.frontend.laser.odometry_record import OdometryRecord
from loopgraph.frontend.laser.revisits import (
    Match,
    Revisits,
    back_anchor,
    back_queries,
    judge,
    keep_back,
    keep_tracked,
    track_prediction,
)
from loopgraph.frontend.laser.scan_map import ScanMap
from loopgraph.frontend.laser.segmentation import Segmenter
from loopgraph.frontend.laser.submap_model import (
    log_observation_likelihood,
    submap_models_of,
)
from loopgraph.frontend.laser.wavelet import haar_approximation
from loopgraph.frontend.scan_geometry import scan_points
from loopgraph.frontend.scan_matching import IcpResult
from loopgraph.frontend.types import Frame, LoopDetection, LoopHypothesis

__all__ = ["LaserBayesConfig", "LaserBayesMethod"]


def _planar(pose: np.ndarray) -> np.ndarray:
    pose = np.asarray(pose, dtype=np.float64)
    return pose if pose.shape == (3, 3) else se3_to_se2(pose)


def _heading_and_position(pose: np.ndarray | None) -> tuple[float, np.ndarray]:
    if pose is None:
        return 0.0, np.zeros(2)
    return float(np.arctan2(pose[1, 0], pose[0, 0])), np.asarray(pose[:2, -1], dtype=np.float64)


class LaserBayesMethod:
    """Appearance-based topological Bayesian loop detection on 2D scans; see the module docstring."""

    name: ClassVar[str] = "laser-bayes"
    Config: ClassVar[type] = LaserBayesConfig

    def __init__(self, config: LaserBayesConfig | None = None) -> None:
        self.config = config or LaserBayesConfig()
        self.reset()

    # ---------------------------------------------------------------------------------- state
    @property
    def frame_indices(self) -> np.ndarray:
        """Frame index of each scan inserted so far, shape (S,), int (a read-only view)."""
        return self._map.frame_indices

    @property
    def submap_labels(self) -> np.ndarray:
        """Submap of each scan inserted so far, shape (S,), int (a read-only view)."""
        return self._map.submap_labels

    @property
    def node_labels(self) -> np.ndarray:
        """Node of each scan inserted so far, shape (S,), int (a read-only view)."""
        return self._map.node_labels

    def reset(self) -> None:
        """Forget every scan, the map and the inference."""
        c = self.config
        self._segmenter = Segmenter(
            c.heading_threshold, c.dissimilarity_factor, c.min_submap_frames, c.node_length
        )
        self._map = ScanMap(c.dimension)  # per slot: frame index, labels, ranges, eigenframe
        self._scans: list = []
        self._previous_position: np.ndarray | None = None
        self.odometry = OdometryRecord(c)  # per scan: pose, path driven, heading-bias moments
        self._targets = IcpTargets(self._scans, self.odometry.poses)  # ICP targets, cached
        self._accepted: list[LoopHypothesis] = []
        # the sequence checks' memory: recent verified matches, accepted pairs, tracking anchor
        self._revisits = Revisits()
        self.history: list[dict] = []
        # seconds per scan: the whole observe (wall and this process's CPU time: on a shared
        # machine the wall time counts the other processes too), its ICP verification, and
        # each PCA rebuild
        self.timing: dict[str, list[float]] = {
            "observe": [],
            "observe_cpu": [],
            "verify": [],
            "pca_rebuild": [],
        }
        self._verify_seconds = 0.0
        self._stop_inference()

    def _stop_inference(self) -> None:
        self._inference = Inference()

    def posterior(self) -> dict[str, np.ndarray]:
        """The current posteriors over mapped submaps and nodes (empty when no inference runs)."""
        return {"submaps": self._inference.submap_belief.copy(), "nodes": self._inference.node_belief.copy()}

    # ------------------------------------------------------------------------------- mapping
    def _insert(self, frame: Frame, ranges: np.ndarray) -> tuple[bool, float]:
        """Segment, store and project one scan; returns (shift reported, distance driven [m])."""
        c = self.config
        heading, position = _heading_and_position(frame.odometry)
        moved = np.zeros(2) if self._previous_position is None else position - self._previous_position
        travel = float(np.linalg.norm(moved))
        self._previous_position = position
        self.odometry.add(None if frame.odometry is None else _planar(frame.odometry), moved, travel)
        step = self._segmenter.update(haar_approximation(ranges, c.wavelet_levels), heading, travel)
        rebuild = self._map.add(frame.index, step.submap, step.node, ranges, step.new_submap)
        self._scans.append(frame.scan)
        if rebuild is not None:
            self.timing["pca_rebuild"].append(rebuild)
        return step.new_submap and self._map.slots > 1, travel

    # ------------------------------------------------------------------------------ decision
    def cycle_chi2(self, first: tuple[int, int, np.ndarray], second: tuple[int, int, np.ndarray]) -> float:
        """``verification.cycle_chi2`` of two matches ``(query slot, match slot, T_match_query)``."""
        return self.odometry.cycle_chi2(first, second)

    def observe(self, frame: Frame) -> LoopDetection:
        """Answer ``frame`` against the mapped scans, then add it to the map."""
        if frame.scan is None:
            raise ValueError(f"method laser-bayes needs a laser scan, frame {frame.index} has none")
        start, cpu = time.perf_counter(), time.process_time()
        self._verify_seconds = 0.0
        c = self.config
        ranges = np.asarray(frame.scan.ranges, dtype=np.float64)
        if c.range_clip > 0:
            ranges = np.minimum(ranges, c.range_clip)
        shifted, travel = self._insert(frame, ranges)
        slot_now = self._map.slots - 1
        n_mapped = int(np.searchsorted(self.frame_indices, frame.index - c.exclusion_window, "right"))
        n_mapped = min(n_mapped, slot_now)
        diagnostics: dict[str, float] = {
            "submap": float(self.submap_labels[slot_now]),
            "node": float(self.node_labels[slot_now]),
            "shift": float(shifted),
            "pca_explained": float(self._map.space.explained),
        }
        candidates: list[LoopHypothesis] = []
        accepted: list[LoopHypothesis] = []
        if n_mapped == 0:
            self._stop_inference()
        else:
            tracked: list[LoopHypothesis] = []
            if c.track_first:
                self._track(frame, slot_now, n_mapped, tracked)
            candidates, accepted = self._decide(
                frame, slot_now, n_mapped, shifted, travel, diagnostics, verify=not tracked
            )
            accepted = tracked + accepted
            if not c.track_first and not any(h.query == frame.index for h in accepted):
                self._track(frame, slot_now, n_mapped, accepted)
            self._track_back(slot_now, accepted)
        self._accepted.extend(accepted)
        elapsed = time.perf_counter() - start
        self.timing["observe"].append(elapsed)
        self.timing["observe_cpu"].append(time.process_time() - cpu)
        self.timing["verify"].append(self._verify_seconds)
        diagnostics["seconds"] = elapsed
        diagnostics["verify_seconds"] = self._verify_seconds
        if c.record_posteriors:
            self.history.append({"query": frame.index, **diagnostics, **self.posterior()})
        distributions = self.posterior() if self._inference.tracking else {}
        # a loop tracked back belongs to an earlier query: the detection carries it as late
        own = tuple(h for h in accepted if h.query == frame.index)
        late = tuple(h for h in accepted if h.query != frame.index)
        diagnostics["late_accepted"] = float(len(late))
        return LoopDetection(frame.index, tuple(candidates), own, diagnostics, distributions, late)

    def _decide(self, frame, slot_now, n_mapped, shifted, travel, diagnostics, verify=True):
        """Inference step and candidates; with ``verify`` the ICP check of a ready decision."""
        c = self.config
        W = self._map.eigenframes[:n_mapped]
        submaps = self.submap_labels[:n_mapped]
        nodes = self.node_labels[:n_mapped]  # non-decreasing: a node's slots are consecutive
        m, n = int(submaps[-1]) + 1, int(nodes[-1]) + 1
        centres, spreads, _ = submap_models_of(self._map.submap_sums(n_mapped, m))
        w_query = self._map.eigenframes[slot_now]
        log_lik = log_observation_likelihood(w_query, centres, spreads)
        lik = np.exp(log_lik)  # eq. 9, in [0, 1]: the trigger and conflict tests use it as is
        if c.likelihood == "gaussian":
            # normalised isotropic density of eq. 8 with per-axis variance sigma_i^2 / lambda
            dim = w_query.shape[0]
            with np.errstate(invalid="ignore"):
                log_lik = dim * log_lik - 0.5 * dim * np.log(spreads / dim)
            log_lik = np.where(np.isnan(log_lik), -np.inf, log_lik)
        node_submap = np.zeros(n, dtype=np.intp)
        node_submap[nodes] = submaps
        state = self._inference
        if not state.tracking and lik.max() < c.trigger_likelihood:
            state = Inference()
        else:
            state = inference_step(state, log_lik, node_submap, shifted and state.tracking, travel,
                                   gamma=c.gamma, epsilon=c.epsilon, node_length=c.node_length,
                                   sigma_nodes=c.sigma_nodes)  # fmt: skip
            best_submap = int(np.argmax(state.submap_belief))
            conflicts = state.conflicts + 1 if lik[best_submap] < c.conflict_likelihood else 0
            state = dataclasses.replace(state, conflicts=conflicts)
        self._inference = state
        diagnostics.update(
            max_likelihood=float(lik.max()),
            best_likelihood_submap=float(np.argmax(lik)),
            tracking=float(state.tracking),
            tracking_steps=float(state.steps),
            mapped_submaps=float(m),
            mapped_nodes=float(n),
        )
        if not state.tracking:
            return [], []
        node_post, submap_post = state.node_belief, state.submap_belief
        diagnostics.update(
            max_node_posterior=float(node_post.max()),
            map_node=float(np.argmax(node_post)),
            node_entropy=entropy(node_post),
            max_submap_posterior=float(submap_post.max()),
            map_submap=float(np.argmax(submap_post)),
            submap_entropy=entropy(submap_post),
            conflicts=float(state.conflicts),
        )
        distances = np.linalg.norm(W - w_query, axis=1)
        order = np.argsort(-node_post, kind="stable")[: c.candidates]
        candidates = []
        for node in order:
            members = np.arange(*np.searchsorted(nodes, [node, node + 1]))
            best = members[np.argmin(distances[members])]
            sub = int(node_submap[node])
            evidence = {
                "node_posterior": float(node_post[node]),
                "submap_posterior": float(submap_post[sub]),
                "likelihood": float(lik[sub]),
                "node": float(node),
                "submap": float(sub),
                "eigen_distance": float(distances[best]),
            }
            candidates.append(
                LoopHypothesis(
                    frame.index,
                    self._map.frame_index(best),
                    float(np.clip(node_post[node], 0, 1)),
                    self.name,
                    evidence,
                )
            )
        accepted = []
        ready = state.steps >= c.confirm_frames and node_post[order[0]] >= c.min_posterior
        if verify and ready and lik[node_submap[order[0]]] >= c.conflict_likelihood:
            q_pts = scan_points(frame.scan)
            groups = []
            for node in order[: c.icp_nodes]:
                members = np.arange(*np.searchsorted(nodes, [node, node + 1]))
                groups.append(members[np.argsort(distances[members], kind="stable")[: c.icp_candidates]])
            started = time.perf_counter()  # the prefilter and the targets' indexes count too
            found_per_node = verify_groups(c, self.odometry, self._targets, q_pts, groups, slot_now, n_mapped)
            self._verify_seconds += time.perf_counter() - started
            for rank, found in enumerate(found_per_node):
                if found is None:
                    continue
                slot, res = found
                hyp = self._hypothesis(
                    frame.index,
                    slot_now,
                    slot,
                    res,
                    candidates[rank].score,
                    {
                        **candidates[rank].evidence,
                        "node_rank": float(rank),
                        "eigen_distance": float(distances[slot]),
                    },
                )
                if self._judge(slot_now, slot, res, hyp, accepted):
                    candidates[rank] = hyp
                    diagnostics["icp_inlier_fraction"] = res.inlier_fraction
                    break
        if state.conflicts >= c.conflict_frames:
            self._stop_inference()
        return candidates, accepted

    def _hypothesis(self, query: int, slot_now: int, slot: int, res: IcpResult, score: float, evidence: dict):
        """The loop hypothesis of an ICP alignment of the query (slot ``slot_now``) onto ``slot``."""
        evidence = dict(evidence)
        evidence.update(
            icp_inlier_fraction=res.inlier_fraction,
            # the DS filter's belief in this loop: the node posterior (the score) is not one
            **{BELIEF_KEY: res.inlier_fraction},
            icp_rmse=res.rmse,
            icp_iterations=float(res.iterations),
            odometry_chi2=self.odometry.chi2(slot_now, slot, res.T_target_source),
            path_length=self.odometry.path_between(slot_now, slot),
        )
        return LoopHypothesis(
            query,
            self._map.frame_index(slot),
            float(np.clip(score, 0.0, 1.0)),
            self.name,
            evidence,
            res.T_target_source,
            res.information * self.config.information_scale,
        )

    def _judge(self, slot_now: int, slot: int, res: IcpResult, hyp: LoopHypothesis, accepted: list) -> bool:
        """``revisits.judge`` of a verified match; appends what it accepts to ``accepted``."""
        c = self.config
        match = Match(slot_now, slot, res.T_target_source, hyp)
        newly = judge(self._revisits, match, self.cycle_chi2, c.consistency_window, c.accept_partners)
        if newly is None:
            return False
        accepted.extend(newly)
        return True

    def _track(self, frame: Frame, slot_now: int, n_mapped: int, accepted: list) -> None:
        """Follow a confirmed revisit: align the query where the last accepted loop predicts it.

        ``_tracked_match`` from the last accepted loop, kept when it passes the cycle test with
        that loop (``revisits.keep_tracked``). A revisit thus gives a constraint per scan while
        the appearance inference hesitates, and a turn inside a revisited place keeps the overlap
        a 180 deg scanner still has.
        """
        c = self.config
        match = self._tracked_match(slot_now, n_mapped, self._revisits.last_accepted, 1.0)
        if match is not None and keep_tracked(self._revisits, match, self.cycle_chi2, c.consistency_window):
            accepted.append(match.hypothesis)

    def _track_back(self, slot_now: int, accepted: list) -> None:
        """Track a revisit back from its first accepted loop (``track_back``; appends to ``accepted``).

        Called when this scan accepted loops. The scans just before a revisit's first accepted
        loop (``revisits.back_queries``) were driven while the appearance inference was being
        confirmed: each is aligned where the nearest accepted loop after it and the odometry
        predict it, onto the scans mapped when it was observed, and kept when it passes the
        cycle test with that loop (``revisits.keep_back``). Each scan is tried once; a success
        is the anchor of the scans before it, so the walk follows the revisit back until
        ``track_window`` scans in a row fail. The loops belong to earlier queries (the detection's
        ``late_accepted``, and ``finish``).
        """
        c = self.config
        if not c.track_back or not accepted:
            return
        indices = self.frame_indices
        for slot in back_queries(self._revisits, slot_now, c.track_window):
            self._revisits.tried_back.add(slot)
            anchor = back_anchor(self._revisits, slot)
            n_mapped = int(np.searchsorted(indices, indices[slot] - c.exclusion_window, "right"))
            match = self._tracked_match(slot, min(n_mapped, slot), anchor, -1.0)
            if match is not None and keep_back(self._revisits, anchor, match, self.cycle_chi2):
                accepted.append(match.hypothesis)

    def _tracked_match(
        self, slot_query: int, n_mapped: int, anchor: Match | None, direction: float
    ) -> Match | None:
        """One ICP run of a stored query scan from the pose the accepted loop ``anchor`` predicts.

        The starts and targets are ``revisits.track_prediction``'s (``track_targets`` of them);
        a result must pass the same fitness, degeneracy and odometry checks as any other match,
        and of those that do the one with the most inliers is kept. ``direction`` is recorded as
        the hypothesis' ``tracked`` evidence (1 forward, -1 back). None when nothing aligns.
        """
        c = self.config
        predicted = track_prediction(
            anchor,
            self.odometry.poses,
            slot_query,
            n_mapped,
            c.track_window,
            c.icp_max_translation,
            c.track_targets,
            c.track_span_from_anchor,
        )
        if not predicted:
            return None
        started = time.perf_counter()
        query_points = scan_points(self._scans[slot_query])
        best = tracked_alignment(
            c, self.odometry, self._targets, query_points, predicted, slot_query, n_mapped
        )
        self._verify_seconds += time.perf_counter() - started
        if best is None:
            return None
        slot, res, shift = best
        query = self._map.frame_index(slot_query)
        evidence = {"tracked": float(direction), "track_shift": shift}
        hyp = self._hypothesis(query, slot_query, slot, res, anchor.hypothesis.score, evidence)
        return Match(slot_query, slot, res.T_target_source, hyp)

    def finish(self) -> list[LoopHypothesis]:
        """Every loop accepted online."""
        return list(self._accepted)
