"""Method laser-bayes end to end on small seeded scan streams."""

import numpy as np
import pytest

from loopgraph.frontend.geometry import relative, se2, se2_params
from loopgraph.frontend.methods import make_method
from loopgraph.frontend.methods.laser_bayes import LaserBayesConfig, LaserBayesMethod
from loopgraph.frontend.types import Frame, LaserScan

ANGLES = np.linspace(-np.pi, np.pi, 181)


def _box_scan(x: float, length: float, angles: np.ndarray = ANGLES) -> np.ndarray:
    """Ranges from (x, 0) at world bearings ``angles`` (heading +x: the beam angles), inside a
    corridor 4 m wide and ``length`` long with notches."""
    ranges = np.full(len(angles), 30.0)
    c, s = np.cos(angles), np.sin(angles)
    with np.errstate(divide="ignore", invalid="ignore"):
        for wall_y in (-2.0, 2.0):
            t = wall_y / s
            bump = 0.6 * (np.floor((x + t * c) / 3.0) % 2)  # notches every 3 m make places distinct
            t = (wall_y + np.sign(wall_y) * bump) / s
            ranges = np.where((t > 0) & (t < ranges), t, ranges)
        for wall_x in (-1.0, length):
            t = (wall_x - x) / c
            ranges = np.where((t > 0) & (t < ranges), t, ranges)
    return np.minimum(ranges, 30.0)


def _corridor_run(laps=2, step=0.5, length=40.0, odometry="forward"):
    """Drive the corridor forward ``laps`` times (teleporting back), scans from the true pose.

    ``odometry="forward"`` keeps driving forward (inconsistent with the teleport); ``"truth"`` is
    the true pose.
    """
    frames, k = [], 0
    xs = np.arange(0.0, length - 5.0, step)
    for _ in range(laps):
        for x in xs:
            # "forward": odometry keeps driving forward, it drifts from the truth
            odo = se2(step * k, 0.0, 0.0) if odometry == "forward" else se2(x, 0.0, 0.0)
            frames.append(
                Frame(
                    k,
                    0.1 * k,
                    scan=LaserScan(_box_scan(x, length), ANGLES, 30.0),
                    odometry=odo,
                    ground_truth=se2(x, 0.0, 0.0),
                )
            )
            k += 1
    return frames


@pytest.fixture(scope="module")
def corridor():
    frames = _corridor_run()
    # a short corridor of 3 m nodes: little uniform mixing, or the node posterior stays flat
    # the odometry gate is off: this odometry contradicts the teleport (see the gate tests)
    method = LaserBayesMethod(
        LaserBayesConfig(exclusion_window=30, node_length=3.0, epsilon=0.001, odometry_gate=0.0)
    )
    detections = [method.observe(f) for f in frames]
    return frames, method, detections


def _decisions(frames, config: LaserBayesConfig) -> list:
    """``finish``'s loops of a fresh method that observed ``frames``."""
    method = LaserBayesMethod(config)
    for f in frames:
        method.observe(f)
    return method.finish()


def test_odometry_gate_rejects_loops_the_odometry_contradicts(corridor):
    frames, method, _ = corridor
    gated = LaserBayesMethod(
        LaserBayesConfig(exclusion_window=30, node_length=3.0, epsilon=0.001, odometry_gate=0.99)
    )
    for f in frames:
        gated.observe(f)
    assert method.finish() and not gated.finish()  # odometry: 35 m apart, ICP: the same place
    for h in method.finish():
        assert h.evidence["odometry_chi2"] > 11.35 and h.evidence["path_length"] > 0


def test_odometry_gate_keeps_loops_the_odometry_agrees_with():
    frames = _corridor_run(odometry="truth")
    gated = LaserBayesMethod(
        LaserBayesConfig(exclusion_window=30, node_length=3.0, epsilon=0.001, odometry_gate=0.99)
    )
    for f in frames:
        gated.observe(f)
    accepted = gated.finish()
    assert len(accepted) >= 5
    assert all(h.evidence["odometry_chi2"] <= 11.35 for h in accepted)


def test_second_lap_closes_loops_with_correct_poses(corridor):
    frames, method, _ = corridor
    accepted = method.finish()
    assert len(accepted) >= 5
    for h in accepted:
        assert 0 <= h.score <= 1 and h.T_match_query is not None and h.information.shape == (3, 3)
        ref = relative(frames[h.match].ground_truth, frames[h.query].ground_truth)
        err = se2_params(relative(ref, h.T_match_query))
        assert np.hypot(err[0], err[1]) < 0.3 and abs(err[2]) < 0.05
        assert h.evidence["icp_inlier_fraction"] >= method.config.icp_min_inliers


def test_no_loop_during_first_lap(corridor):
    frames, _, detections = corridor
    first_lap = len(frames) // 2
    assert not any(d.accepted for d in detections[:first_lap])


def test_diagnostics_and_posterior_are_exposed(corridor):
    _, method, detections = corridor
    tracked = [d for d in detections if d.diagnostics.get("tracking")]
    assert tracked
    for key in ("max_node_posterior", "node_entropy", "map_submap", "max_likelihood", "submap"):
        assert key in tracked[-1].diagnostics
    post = method.posterior()
    assert np.isclose(post["nodes"].sum(), 1.0) and np.isclose(post["submaps"].sum(), 1.0)
    for d in tracked:  # the posteriors travel with each detection, for the recorder
        assert set(d.distributions) == {"nodes", "submaps"}
        assert np.isclose(d.distributions["nodes"].sum(), 1.0)
    assert all(not d.distributions for d in detections if not d.diagnostics.get("tracking"))
    assert len(method.history) == len(detections)
    assert method.timing["pca_rebuild"] and len(method.timing["observe"]) == len(detections)
    assert len(method.timing["verify"]) == len(detections)
    assert all(0 <= v <= t for v, t in zip(method.timing["verify"], method.timing["observe"], strict=True))


def test_config_validation_and_registry():
    with pytest.raises(ValueError):
        LaserBayesConfig(gamma=1.5)
    with pytest.raises(ValueError):
        LaserBayesConfig(dimension=0)
    with pytest.raises(ValueError):
        LaserBayesConfig(odometry_gate=1.5)
    with pytest.raises(ValueError):
        LaserBayesConfig(odometry_sigma_floor=(0.5, 0.0))
    assert isinstance(make_method("laser-bayes", {"dimension": 20}), LaserBayesMethod)


def test_needs_a_scan_and_a_fixed_beam_count():
    method = LaserBayesMethod()
    with pytest.raises(ValueError, match="laser scan"):
        method.observe(Frame(0, 0.0, odometry=se2(0, 0, 0)))
    method.observe(Frame(0, 0.0, scan=LaserScan(np.ones(10), np.linspace(0, 1, 10), 5.0)))
    with pytest.raises(ValueError, match="beam count"):
        method.observe(Frame(1, 0.1, scan=LaserScan(np.ones(11), np.linspace(0, 1, 11), 5.0)))


def test_carmen_loop_truth_from_reference_poses():
    from loopgraph.frontend.datasets.carmen_sequence import (
        CARMEN_LOOP_MIN_GAP,
        CARMEN_LOOP_RADIUS,
        with_loop_truth,
    )
    from loopgraph.frontend.types import Sequence

    xs = [0.0] * 3 + [100.0] * (CARMEN_LOOP_MIN_GAP - 3) + [1.0]  # last frame: CARMEN_LOOP_MIN_GAP
    frames = tuple(Frame(k, float(k), ground_truth=se2(x, 0.0, 0.0)) for k, x in enumerate(xs))
    truth = with_loop_truth(Sequence("t", frames)).loop_truth
    last = len(frames) - 1
    assert last == CARMEN_LOOP_MIN_GAP and truth[last, 0] and not truth[last, 1]  # frame 1 is too recent
    assert truth.sum() == 1 and CARMEN_LOOP_RADIUS == 3.0


def _method(**options) -> LaserBayesMethod:
    return LaserBayesMethod(LaserBayesConfig(exclusion_window=30, node_length=3.0, epsilon=0.001, **options))


def test_cycle_check_tells_consistent_matches_from_a_slid_one():
    frames = _corridor_run(odometry="truth")
    method = _method(consistency_window=10)
    for f in frames:
        method.observe(f)
    q1, q2 = len(frames) - 6, len(frames) - 3
    m1, m2 = q1 - len(frames) // 2, q2 - len(frames) // 2
    true = [relative(frames[m].ground_truth, frames[q].ground_truth) for q, m in ((q1, m1), (q2, m2))]
    assert method.cycle_chi2((q1, m1, true[0]), (q2, m2, true[1])) < 1.0
    slid = se2(1.0, 0.0, 0.0) @ true[1]  # the second match slid 1 m along the corridor
    assert method.cycle_chi2((q1, m1, true[0]), (q2, m2, slid)) > 11.35


def test_a_lone_match_waits_for_a_consistent_successor():
    frames = _corridor_run(odometry="truth")
    lone = _method(consistency_window=10, accept_partners=False, track_window=0)
    free = _method(consistency_window=0, accept_partners=False, track_window=0)
    for f in frames:
        lone.observe(f)
        free.observe(f)
    first_free, first_lone = free.finish()[0].query, lone.finish()[0].query
    assert first_lone > first_free  # the first verified match of a revisit needs a successor
    assert len(lone.finish()) >= len(free.finish()) - 3
    # with partners (the default) that first match is accepted once its successor agrees
    partners = _method(consistency_window=10, accept_partners=True, track_window=0)
    for f in frames:
        partners.observe(f)
    assert partners.finish()[0].query == first_free


def test_partners_and_tracking_add_correct_constraints_to_a_revisit():
    frames = _corridor_run(odometry="truth")
    base = dict(exclusion_window=30, node_length=3.0, epsilon=0.001)
    plain, more = (
        LaserBayesMethod(LaserBayesConfig(**base, accept_partners=False, track_window=0)),
        LaserBayesMethod(LaserBayesConfig(**base, accept_partners=True, track_window=10)),
    )
    for f in frames:
        plain.observe(f)
        more.observe(f)
    few, many = plain.finish(), more.finish()
    assert few and len({h.query for h in many}) > len({h.query for h in few})
    # the first verified match of the revisit, dropped before, is a constraint now
    assert min(h.query for h in many) < min(h.query for h in few)
    for h in many:
        ref = relative(frames[h.match].ground_truth, frames[h.query].ground_truth)
        err = se2_params(relative(ref, h.T_match_query))
        assert np.hypot(err[0], err[1]) < 0.3 and abs(err[2]) < 0.05


def test_tracking_follows_a_real_revisit_with_correct_poses(shared_data):
    """ACES up to scan 280 (a revisit from scan 248): tracked loops where appearance hesitates."""
    from loopgraph.eval.loop_metrics import loop_pose_errors, wrong_pose
    from loopgraph.frontend.datasets.carmen_sequence import carmen_sequence

    sequence = carmen_sequence(
        shared_data / "carmen" / "aces-corrected.log.gz", odometry="reference+noise", seed=0
    )
    frames = sequence.frames[:280]
    reference = np.asarray([f.ground_truth for f in frames])
    runs = {}
    plain = {"accept_partners": False, "track_window": 0}
    for name, extra in (("plain", plain), ("tracked", {"accept_partners": True, "track_window": 10})):
        runs[name] = _decisions(frames, LaserBayesConfig(record_posteriors=False, **extra))
    tracked = [h for h in runs["tracked"] if h.evidence.get("tracked")]
    assert tracked and len({h.query for h in runs["tracked"]}) > len({h.query for h in runs["plain"]})
    pairs = np.asarray([(h.query, h.match) for h in tracked])
    errors = loop_pose_errors(pairs, np.asarray([h.T_match_query for h in tracked]), reference)
    assert not wrong_pose(errors).any()


def test_a_half_scan_driven_the_other_way_does_not_pass_the_fitness_bounds():
    """A 180 deg scanner turned around at the same place sees what it had behind it."""
    from loopgraph.frontend.laser.verification import icp_fit_accepted
    from loopgraph.frontend.scan_geometry import scan_points
    from loopgraph.frontend.scan_matching import icp_2d_batch

    config = LaserBayesConfig()
    half = np.linspace(-np.pi / 2, np.pi / 2, 181)
    x, length = 12.0, 40.0
    forward = LaserScan(_box_scan(x, length, half), half, 30.0)
    turned = LaserScan(_box_scan(x + 1.0, length, half + np.pi), half, 30.0)
    T_true = se2(1.0, 0.0, np.pi)  # the turned scan in the forward scan's frame
    res = icp_2d_batch(scan_points(turned), scan_points(forward), T_true[None])[0]
    assert not icp_fit_accepted(res, config)
    # the same two places seen by full circles overlap and align
    full = np.linspace(-np.pi, np.pi, 361)[:-1]
    a = LaserScan(_box_scan(x, length, full), full, 30.0)
    b = LaserScan(_box_scan(x + 1.0, length, full + np.pi), full, 30.0)
    res = icp_2d_batch(scan_points(b), scan_points(a), T_true[None])[0]
    assert icp_fit_accepted(res, config)
    err = se2_params(relative(T_true, res.T_target_source))
    assert np.hypot(err[0], err[1]) < 0.05 and abs(err[2]) < 0.01


def test_tracking_back_adds_correct_loops_before_a_revisits_first_one():
    frames = _corridor_run(odometry="truth")
    base = dict(exclusion_window=30, node_length=3.0, epsilon=0.001, record_posteriors=False)
    runs = {}
    for back in (False, True):
        runs[back] = _decisions(frames, LaserBayesConfig(**base, track_back=back))
    forward, both = runs[False], runs[True]
    back = [h for h in both if h.evidence.get("tracked") == -1.0]
    assert back and min(h.query for h in both) < min(h.query for h in forward)
    assert {(h.query, h.match) for h in forward} <= {(h.query, h.match) for h in both}
    for h in back:
        ref = relative(frames[h.match].ground_truth, frames[h.query].ground_truth)
        err = se2_params(relative(ref, h.T_match_query))
        assert np.hypot(err[0], err[1]) < 0.3 and abs(err[2]) < 0.05
        assert h.query - h.match >= base["exclusion_window"]  # only scans mapped when it was seen


def test_the_detections_carry_the_loops_tracked_back_as_late_for_their_earlier_queries():
    frames = _corridor_run(odometry="truth")
    method = LaserBayesMethod(
        LaserBayesConfig(exclusion_window=30, node_length=3.0, epsilon=0.001, record_posteriors=False)
    )
    detections = [method.observe(f) for f in frames]
    late = [(d.query, h) for d in detections for h in d.late_accepted]
    assert all(h.query < query for query, h in late)
    assert any(h.evidence.get("tracked") == -1.0 for _, h in late)  # tracked back
    online = {(h.query, h.match) for d in detections for h in d.decided}
    assert online == {(h.query, h.match) for h in method.finish()}


def test_tracking_first_replaces_the_appearance_check_while_a_revisit_is_followed():
    frames = _corridor_run(odometry="truth")
    base = dict(
        exclusion_window=30, node_length=3.0, epsilon=0.001, record_posteriors=False, track_back=False
    )
    runs = {}
    for first in (False, True):
        runs[first] = _decisions(frames, LaserBayesConfig(**base, track_first=first))
    checked, first = runs[False], runs[True]
    tracked = [h for h in first if h.evidence.get("tracked")]
    assert tracked and not any(h.evidence.get("tracked") for h in checked)
    # a tracked scan skips the appearance check (it has no other loop), and no query is lost
    assert not {h.query for h in tracked} & {h.query for h in first if not h.evidence.get("tracked")}
    assert {h.query for h in first} >= {h.query for h in checked}
    for h in first:
        ref = relative(frames[h.match].ground_truth, frames[h.query].ground_truth)
        err = se2_params(relative(ref, h.T_match_query))
        assert np.hypot(err[0], err[1]) < 0.3 and abs(err[2]) < 0.05


def test_tracking_onto_local_submaps_follows_more_of_a_real_revisit(shared_data):
    """ACES up to scan 280: merged neighbours give the tracking the overlap one scan lacks."""
    from loopgraph.eval.loop_metrics import loop_pose_errors, wrong_pose
    from loopgraph.frontend.datasets.carmen_sequence import carmen_sequence

    sequence = carmen_sequence(
        shared_data / "carmen" / "aces-corrected.log.gz", odometry="reference+noise", seed=0
    )
    frames = sequence.frames[:280]
    reference = np.asarray([f.ground_truth for f in frames])
    runs = {
        k: _decisions(frames, LaserBayesConfig(record_posteriors=False, track_submap_scans=k)) for k in (0, 2)
    }
    alone, merged = ({h.query for h in runs[k] if h.evidence.get("tracked")} for k in (0, 2))
    assert len(merged) > len(alone)
    pairs = np.asarray([(h.query, h.match) for h in runs[2]])
    errors = loop_pose_errors(pairs, np.asarray([h.T_match_query for h in runs[2]]), reference)
    assert not wrong_pose(errors).any()


def test_tracking_near_its_prediction_keeps_only_alignments_close_to_it(shared_data):
    """ACES up to scan 280 with the tracked alignments bound to 5 cm of their prediction."""
    from loopgraph.eval.loop_metrics import loop_pose_errors, wrong_pose
    from loopgraph.frontend.datasets.carmen_sequence import carmen_sequence

    sequence = carmen_sequence(
        shared_data / "carmen" / "aces-corrected.log.gz", odometry="reference+noise", seed=0
    )
    frames = sequence.frames[:280]
    reference = np.asarray([f.ground_truth for f in frames])
    options = dict(record_posteriors=False, track_submap_scans=2, track_span_from_anchor=True)
    free, bound = (
        _decisions(frames, LaserBayesConfig(**options, track_max_shift=shift)) for shift in (0.0, 0.05)
    )
    shifts = [h.evidence["track_shift"] for h in bound if h.evidence.get("tracked")]
    assert shifts and max(shifts) <= 0.05
    # without the bound some tracked alignments end farther from their prediction
    assert max(h.evidence["track_shift"] for h in free if h.evidence.get("tracked")) > 0.05
    pairs = np.asarray([(h.query, h.match) for h in bound])
    errors = loop_pose_errors(pairs, np.asarray([h.T_match_query for h in bound]), reference)
    assert not wrong_pose(errors).any()
    with pytest.raises(ValueError, match="track_max_shift"):
        LaserBayesConfig(track_max_shift=-0.1)
