"""Parameters of method ``laser-bayes`` (``frontend.methods.laser_bayes``), checked on creation.

The deviations from the paper that set several defaults are documented in the method's module.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LaserBayesConfig"]


@dataclass(frozen=True)
class LaserBayesConfig:
    """Parameters of method ``laser-bayes``.

    Attributes
    ----------
    dimension : int
        lambda, eigenvectors of the map space (paper: 40; 20-80 all fine).
    wavelet_levels : int
        db1 levels of the segmentation's compression (paper: 3).
    heading_threshold : float
        Heading change since the submap start that starts a new submap [rad].
    dissimilarity_factor : float
        Successive-scan dissimilarity, as a multiple of the recent median, that starts a submap.
    min_submap_frames : int
        Smallest submap [scans].
    node_length : float
        phi_node, the length of a topological node [m] (paper: 10).
    gamma : float
        Probability that a reported submap shift is real (eq. 22).
    sigma_nodes : float
        sigma_t of eq. 21 [nodes].
    epsilon : float
        Uniform mass mixed into every prior (see the deviations).
    exclusion_window : int
        Scans just before the query that are not yet part of the map [scans].
    trigger_likelihood : float
        Eq. 9 likelihood of the best mapped submap that starts an inference.
    conflict_likelihood : float
        Likelihood of the MAP submap below which a scan conflicts with the running hypothesis.
    conflict_frames : int
        Consecutive conflicting scans that make the inference report the hypothesis false.
    confirm_frames : int
        Scans of a running inference before it may decide a loop.
    min_posterior : float
        Node posterior needed to decide a loop.
    likelihood : str
        ``"paper"``: eq. 9 in the Bayes update; ``"gaussian"``: the normalised density of eq. 8 with
        per-axis variance ``sigma_i^2 / lambda`` (a deviation: eq. 9 lacks the normalising
        constant, so a wide submap explains every scan).
    range_clip : float
        Ranges above this are clipped before the PCA [m]; 0 keeps the raw ranges (as the paper;
        see the deviations for the default of 20 m).
    candidates : int
        Scored candidates kept per query.
    icp_nodes : int
        Nodes of highest posterior whose scans ICP tries, in posterior order; the first that aligns
        is the loop.
    icp_candidates : int
        Scans per tried node (nearest to the query in the map space) tried by ICP.
    icp_start_degrees : tuple of float
        Initial rotations of the ICP runs on each candidate scan [deg]; the converged run with the
        most inliers is kept (``frontend.icp_multistart.icp_2d_multistart``).
    icp_screen : tuple of (int, float)
        ``(iteration, fraction)`` pairs: an ICP run with fewer point-to-line inliers than
        ``fraction`` of the query's points at that iteration, or at the pose of a better run, is
        stopped as failed (``frontend.scan_matching.icp_2d_batch``); empty runs every start to
        the end.
    icp_fraction_screen : tuple of (int, float)
        ``(iteration, fraction)`` pairs of the inlier test of ``icp_screen`` alone, without the
        test against a better run's pose (``frontend.scan_matching.icp_2d_batch``'s
        ``fraction_screen``), for the appearance search's runs: stops the runs that stall at
        the final gate far from the fitness an accepted loop needs (speed, issue 20, fifth
        session: the default, 0.45 at iterations 12 and 16 and 0.5 at 20, ramping from
        ``icp_screen``'s towards ``icp_min_inliers``, was chosen by the leave-one-building-out
        table of ``docs/benchmarks/laser_bayes.md``); empty screens nothing more.
    icp_coarse_points : int
        Until the first screening iteration ICP matches only about this many query points,
        evenly spaced (coarse to fine; the stride is the query's point count over this);
        0 matches every point.
    icp_prefilter : bool
        Skip ICP on a candidate scan whose odometry distance from the query already fails the
        odometry gate for any translation ICP may accept (exact: the same loops, less work).
    icp_min_inliers : float
        Smallest ICP inlier fraction of an accepted loop.
    icp_max_rmse : float
        Largest ICP inlier RMSE of an accepted loop [m].
    icp_max_translation : float
        Largest ICP translation of an accepted loop [m] (the match is the node's nearest scan).
    icp_inlier_distance : float
        Point-to-line residual counted as an ICP inlier [m].
    odometry_gate : float
        Chi-square probability (3 DoF) of the odometry-consistency gate on an ICP-verified loop
        (see the deviations); 0 disables it.
    odometry_sigma_xy : float
        Odometry translation uncertainty per metre driven between match and query [m/m].
    odometry_sigma_xy_quadratic : float
        Odometry translation uncertainty per square metre driven [m/m^2]: a heading error that
        grows with the path displaces the position by its integral, which grows with its square.
        0 by default: ``odometry_bias_correction`` predicts that displacement instead of allowing
        it in every direction (3e-4 before it; see the method's deviations).
    odometry_sigma_theta : float
        Odometry heading uncertainty per metre driven between match and query [rad/m].
    odometry_bias_correction : bool
        Before the translation test, correct the odometry for the constant heading bias that
        explains the match's heading difference (``verification.heading_bias_lever``): the
        position error a drifting heading causes is then allowed in its own direction and size
        only, not in every direction as the quadratic sigma allows it.
    odometry_sigma_floor : tuple
        Smallest gate sigmas (translation [m], heading [rad]), for short separations.
    information_scale : float
        Factor on the ICP information: its residuals are correlated and ``J^T J / sigma^2`` is far
        too confident (sub-millimetre). With 0.1 the GNC back end rejected every loop on ACES
        (seed 0: 13 proposed, 6 correct, ATE 3.27 -> 4.67 m); with 1e-4 it kept the 6 correct ones
        (ATE 1.35 m).
    icp_max_condition : float
        Largest condition number of the translation block of the ICP information: a larger one
        is a degenerate alignment (a corridor lets the scan slide along its axis) and is rejected.
    icp_max_sigma : float
        Largest position standard deviation [m] an alignment may state (its information times
        ``information_scale``, ``verification.stated_sigma``); 0: no bound. 0.5 m is the
        wrong-pose tolerance: a loop that cannot place itself within it cannot claim a right pose
        (Freiburg 079: the one wrong-pose loop ``staged`` keeps states 1.3 m, issue 20).
    consistency_window : int
        A verified match is accepted only when it agrees with another verified match of the last
        ``consistency_window`` queries (see the deviations); 0 disables the check.
    consistency_sigma : tuple
        Sigmas of that agreement test: translation ``a + b L`` [m] and heading ``c + d L`` [rad],
        ``L`` the path driven between the two queries plus between the two matches [m].
    accept_partners : bool
        When a verified match is accepted by the sequence check, accept the earlier verified
        matches it agrees with as well (the first match of a revisit is otherwise lost).
    track_window : int
        Scans after an accepted loop during which the query is also aligned where that loop and
        the odometry predict it (``LaserBayesMethod._track``); 0 turns the tracking off.
    track_targets : int
        Mapped scans nearest the tracking's prediction that ICP tries (one run each from the
        predicted pose); the passing alignment with the most inliers is kept.
    track_min_inliers : float
        Smallest ICP inlier fraction of a tracked alignment (started at the pose the odometry
        and an accepted loop predict, and checked against that loop by the cycle test).
    track_submap_scans : int
        ICP target of the tracking (forward and back): the mapped scans this many either side of
        each target scan merged into its frame by the odometry (``frontend.laser.local_submap``),
        so that a query 2-3 m off or round a corner still overlaps it; 0 aligns onto the scan
        alone. The constraint stays between the query and the target scan.
    track_span_from_anchor : bool
        The tracking's targets are searched around the anchor's match within 4 mapped scans per
        scan between the query and its anchor loop, at least 40 (True), or within 4 per scan of
        ``track_window`` (False, the third session's reach); see ``revisits.track_prediction``.
    track_fraction_screen : tuple of (int, float)
        ``icp_fraction_screen`` for the tracking's runs (speed, issue 20, sixth session: off by
        default; measured in ``docs/benchmarks/laser_bayes.md``); empty screens nothing.
    track_max_shift : float
        Largest distance of a tracked alignment from the pose the anchor and the odometry
        predicted, its ICP start [m] (the tracking's prior is the odometry of a few scans, far
        more precise than across a loop); 0 does not bound it.
    icp_submap_scans : int
        The same for the appearance search's ICP check (its candidate scans); 0 the scan alone.
    icp_ambiguity_offsets : tuple of float
        Uniqueness test of the appearance search's alignments (``frontend.laser.ambiguity``):
        ICP is run again onto the same target from starts displaced by +-each offset [m] along
        the alignment's weakest translation direction, and the alignment is rejected when one
        of them converges farther than ``icp_ambiguity_distance`` from it with at least
        ``icp_ambiguity_ratio`` of its inliers (an alias along a corridor); empty: no test.
    icp_ambiguity_distance : float
        Distance from the alignment beyond which a converged run is another solution [m].
    icp_ambiguity_ratio : float
        Inlier fraction of another solution, relative to the alignment's, that makes it ambiguous.
    icp_place_ratio : float
        Distinctiveness test of the appearance search's alignments (Lowe's ratio test on the
        candidate places, ``frontend.laser.alignment``): an alignment is rejected when the
        query's alignment onto another node's scan passes the fitness bounds with at least this
        fraction of its inliers at a pose the odometry gate excludes; 0: no test.
    track_first : bool
        Track a followed revisit before the appearance search's ICP check, and skip that check
        when the tracking aligns (one ICP run instead of up to ``icp_nodes x icp_candidates x
        starts``); otherwise the tracking runs only when the check found nothing.
    track_back : bool
        When loops are accepted, also align the scans before a revisit's first one where the
        nearest accepted loop and the odometry predict them, back until ``track_window`` scans
        in a row fail (``LaserBayesMethod._track_back``).
    record_posteriors : bool
        Keep every scan's posteriors in ``history``.
    """

    dimension: int = 40
    wavelet_levels: int = 3
    heading_threshold: float = float(np.pi / 2)
    dissimilarity_factor: float = 4.0
    min_submap_frames: int = 10
    node_length: float = 10.0
    gamma: float = 0.6
    sigma_nodes: float = 1.0
    epsilon: float = 0.05
    exclusion_window: int = 50
    trigger_likelihood: float = 0.3
    conflict_likelihood: float = 0.05
    conflict_frames: int = 10
    confirm_frames: int = 5
    min_posterior: float = 0.3
    likelihood: str = "paper"
    range_clip: float = 20.0
    candidates: int = 5
    icp_nodes: int = 8
    icp_candidates: int = 3
    icp_start_degrees: tuple = (0.0, 20.0, -20.0, 40.0, -40.0)
    icp_screen: tuple = ((3, 0.3), (8, 0.4))
    icp_fraction_screen: tuple = ((12, 0.45), (16, 0.45), (20, 0.5))
    icp_coarse_points: int = 60
    icp_prefilter: bool = True
    icp_min_inliers: float = 0.6
    icp_max_rmse: float = 0.04
    icp_max_translation: float = 3.0
    icp_inlier_distance: float = 0.1
    odometry_gate: float = 0.99
    odometry_sigma_xy: float = 0.02
    odometry_sigma_xy_quadratic: float = 0.0
    odometry_sigma_theta: float = 0.004
    odometry_bias_correction: bool = True
    odometry_sigma_floor: tuple = (0.5, 0.1)
    information_scale: float = 1e-4
    icp_max_condition: float = 50.0
    icp_max_sigma: float = 0.0
    consistency_window: int = 10
    consistency_sigma: tuple = (0.1, 0.05, 0.02, 0.01)
    accept_partners: bool = True
    track_window: int = 30
    track_targets: int = 3
    track_min_inliers: float = 0.6
    track_submap_scans: int = 2
    track_span_from_anchor: bool = True
    track_max_shift: float = 0.5
    track_fraction_screen: tuple = ()
    icp_submap_scans: int = 0
    icp_ambiguity_offsets: tuple = (1.0, 2.0, 3.0, 4.0)
    icp_ambiguity_distance: float = 0.5
    icp_ambiguity_ratio: float = 0.9
    icp_place_ratio: float = 0.0
    track_first: bool = True
    track_back: bool = True
    record_posteriors: bool = True

    def __post_init__(self) -> None:
        # a TOML / JSON round trip gives lists: the screens are pairs, kept as tuples
        for name in ("icp_screen", "icp_fraction_screen", "track_fraction_screen"):
            try:
                screens = tuple((int(i), float(f)) for i, f in getattr(self, name))
            except (TypeError, ValueError):
                raise ValueError(
                    f"{name} must be (iteration, fraction) pairs, got {getattr(self, name)!r}"
                ) from None
            object.__setattr__(self, name, screens)
        ints = (
            "dimension",
            "min_submap_frames",
            "exclusion_window",
            "conflict_frames",
            "candidates",
            "icp_nodes",
            "icp_candidates",
            "track_targets",
        )
        for name in ints:
            if int(getattr(self, name)) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.wavelet_levels < 0 or self.confirm_frames < 1:
            raise ValueError("wavelet_levels must be >= 0 and confirm_frames >= 1")
        for name in (
            "gamma",
            "epsilon",
            "trigger_likelihood",
            "conflict_likelihood",
            "min_posterior",
            "icp_min_inliers",
            "track_min_inliers",
            "icp_ambiguity_ratio",
            "icp_place_ratio",
            "odometry_gate",
        ):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        for name in (
            "heading_threshold",
            "dissimilarity_factor",
            "node_length",
            "sigma_nodes",
            "icp_max_rmse",
            "icp_max_translation",
            "icp_inlier_distance",
            "information_scale",
            "icp_ambiguity_distance",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")
        if self.likelihood not in ("paper", "gaussian"):
            raise ValueError(f"likelihood must be 'paper' or 'gaussian', got {self.likelihood!r}")
        for name in ("range_clip", "track_max_shift", "icp_max_sigma"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if min(self.odometry_sigma_xy, self.odometry_sigma_xy_quadratic, self.odometry_sigma_theta) < 0:
            raise ValueError("odometry_sigma_xy, _xy_quadratic and odometry_sigma_theta must be >= 0")
        if self.icp_coarse_points < 0:
            raise ValueError(f"icp_coarse_points must be >= 0, got {self.icp_coarse_points}")
        for name in ("track_window", "track_submap_scans", "icp_submap_scans"):
            if int(getattr(self, name)) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.consistency_window < 0 or not self.icp_max_condition >= 1:
            raise ValueError("consistency_window must be >= 0 and icp_max_condition >= 1")
        sigma = tuple(self.consistency_sigma)
        if len(sigma) != 4 or not all(float(v) >= 0 for v in sigma) or not (sigma[0] > 0 and sigma[2] > 0):
            raise ValueError(f"consistency_sigma must be (a > 0, b >= 0, c > 0, d >= 0), got {sigma}")
        offsets = tuple(float(v) for v in self.icp_ambiguity_offsets)
        if not all(v > 0 for v in offsets):
            raise ValueError(f"icp_ambiguity_offsets must be positive distances [m], got {offsets}")
        object.__setattr__(self, "icp_ambiguity_offsets", offsets)
        if len(tuple(self.icp_start_degrees)) == 0:
            raise ValueError("icp_start_degrees needs at least one angle")
        floor = tuple(self.odometry_sigma_floor)
        if len(floor) != 2 or not all(float(v) > 0 for v in floor):
            raise ValueError(f"odometry_sigma_floor must be two positive sigmas, got {floor}")
