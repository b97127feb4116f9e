"""Uniqueness test of laser-bayes alignments (frontend.laser.ambiguity) on synthetic scenes."""

import numpy as np
import pytest

from loopgraph.frontend.geometry import se2, se2_inverse
from loopgraph.frontend.laser.alignment import verify_groups
from loopgraph.frontend.laser.ambiguity import (
    alternative_starts,
    ambiguous_alignments,
    weakest_direction,
)
from loopgraph.frontend.laser.config import LaserBayesConfig
from loopgraph.frontend.laser.local_submap import IcpTargets
from loopgraph.frontend.laser.odometry_record import OdometryRecord
from loopgraph.frontend.scan_geometry import icp_target, scan_points
from loopgraph.frontend.scan_matching import icp_2d
from loopgraph.frontend.types import LaserScan

SPACING = 0.05  # [m] between sampled wall points
RANGE = 10.0  # [m] the simulated scanner's reach


def _polyline(corners):
    """Points every SPACING along the segments between consecutive corners, (N, 2) [m]."""
    out = []
    for a, b in zip(corners[:-1], corners[1:], strict=True):
        a, b = np.asarray(a, float), np.asarray(b, float)
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / SPACING)))
        out.append(a + np.linspace(0.0, 1.0, n, endpoint=False)[:, None] * (b - a))
    return np.concatenate(out)


def _corridor(period=1.0, length=60.0):
    """Two walls 2 m apart along x; the upper one has a 0.4 m wide, 0.2 m deep recess every period."""
    corners = []
    for x in np.arange(-length / 2, length / 2, period):
        corners += [(x, 1.0), (x + period - 0.4, 1.0), (x + period - 0.4, 1.2), (x + period, 1.2)]
    upper = _polyline(corners)
    lower = _polyline([(-length / 2, -1.0), (length / 2, -1.0)])
    return np.concatenate([upper, lower])


def _room_corner():
    """Two walls meeting at (4, 3) and a 1 m box in front of them, (N, 2) [m]."""
    walls = _polyline([(4.0, -4.0), (4.0, 3.0), (-4.0, 3.0)])
    box = _polyline([(1.0, 0.0), (2.0, 0.0), (2.0, 1.0), (1.0, 1.0), (1.0, 0.0)])
    return np.concatenate([walls, box])


def _scan(world, pose, rng):
    """The world points within RANGE of ``pose`` in its frame, with 1 cm seeded noise."""
    local = world @ pose[:2, :2] - pose[:2, 2] @ pose[:2, :2]
    local = local[np.linalg.norm(local, axis=1) < RANGE]
    return local + rng.normal(0.0, 0.01, local.shape)


def _aligned(world, rng):
    """Target and query scans of ``world`` and the ICP alignment of the query from near the truth."""
    T_world_target, T_world_query = se2(0.0, 0.0, 0.0), se2(0.3, 0.1, 0.05)
    target, query = _scan(world, T_world_target, rng), _scan(world, T_world_query, rng)
    truth = se2_inverse(T_world_target) @ T_world_query
    res = icp_2d(query, target, se2(0.35, 0.05, 0.04))
    return icp_target(target), query, res, truth


def _unique_test(target, query, res):
    return ambiguous_alignments(
        query,
        [(target, res)],
        (1.0, 2.0, 3.0, 4.0),
        0.5,
        0.9,
        0.04,
        inlier_distance=0.1,
        screen=((3, 0.3), (8, 0.4)),
        coarse_stride=max(1, len(query) // 60),
    )


def test_corridor_with_periodic_recesses_is_ambiguous():
    target, query, res, truth = _aligned(_corridor(), np.random.default_rng(0))
    # the alignment itself is right and passes the method's fitness bounds
    assert res.converged and res.inlier_fraction > 0.9 and res.rmse < 0.02
    assert np.linalg.norm(res.T_target_source[:2, 2] - truth[:2, 2]) < 0.05
    # the weakest direction is the corridor's axis (x of the target, seen from the query frame)
    v = res.T_target_source[:2, :2] @ weakest_direction(res.information)
    assert abs(v[0]) > 0.99
    # a start one period along the axis converges to the alias a period away, as good
    alias = icp_2d(query, target[0], alternative_starts(res.T_target_source, res.information, [1.0])[0])
    assert alias.converged
    assert 0.9 < np.linalg.norm(alias.T_target_source[:2, 2] - res.T_target_source[:2, 2]) < 1.1
    assert alias.inlier_fraction > 0.9 * res.inlier_fraction
    assert _unique_test(target, query, res) == [True]


def test_room_corner_is_unique():
    target, query, res, truth = _aligned(_room_corner(), np.random.default_rng(0))
    assert res.converged and res.inlier_fraction > 0.9 and res.rmse < 0.02
    assert np.linalg.norm(res.T_target_source[:2, 2] - truth[:2, 2]) < 0.05
    assert _unique_test(target, query, res) == [False]


def test_both_scenes_batched_keep_their_own_answers():
    rng = np.random.default_rng(1)
    corridor, room = _aligned(_corridor(), rng), _aligned(_room_corner(), rng)
    # one query only per call: the corridor's query onto both is not the test; each on its own
    flags = [_unique_test(t, q, r)[0] for t, q, r, _ in (corridor, room)]
    assert flags == [True, False]


def test_no_offsets_tests_nothing():
    target, query, res, _ = _aligned(_corridor(), np.random.default_rng(0))
    assert ambiguous_alignments(query, [(target, res)], (), 0.5, 0.9, 0.04, inlier_distance=0.1) == [False]


def test_alternative_starts_are_displaced_both_ways_along_the_weakest_direction():
    information = np.diag([1.0, 9.0, 4.0])  # weakest along x of the query frame
    T = se2(1.0, 2.0, np.pi / 2)
    starts = alternative_starts(T, information, [1.5, 3.0])
    assert starts.shape == (4, 3, 3)
    # in the target frame the query's x axis is the target's y axis (heading 90 deg)
    shifts = starts[:, :2, 2] - T[:2, 2]
    assert np.allclose(np.abs(shifts[:, 1]), [1.5, 3.0, 1.5, 3.0]) and np.allclose(shifts[:, 0], 0.0)
    assert np.allclose(np.sign(shifts[:, 1]), [1, 1, -1, -1])
    assert np.allclose(starts[:, :2, :2], T[:2, :2])  # the heading is not changed


def test_config_checks_the_ambiguity_options():
    assert LaserBayesConfig(icp_ambiguity_offsets=[1, 2]).icp_ambiguity_offsets == (1.0, 2.0)
    with pytest.raises(ValueError, match="icp_ambiguity_offsets"):
        LaserBayesConfig(icp_ambiguity_offsets=(1.0, -1.0))
    with pytest.raises(ValueError, match="icp_ambiguity_ratio"):
        LaserBayesConfig(icp_ambiguity_ratio=1.5)
    with pytest.raises(ValueError, match="icp_ambiguity_distance"):
        LaserBayesConfig(icp_ambiguity_distance=0.0)


def _as_scan(points):
    """A LaserScan whose end points are ``points`` (N, 2) [m]."""
    order = np.argsort(np.arctan2(points[:, 1], points[:, 0]))
    p = points[order]
    return LaserScan(np.linalg.norm(p, axis=1), np.arctan2(p[:, 1], p[:, 0]), 30.0)


def _twin_rooms(place_ratio):
    """verify_groups of a query in a room onto that room (slot 0) and its twin 20 m away (slot 1)."""
    rng = np.random.default_rng(2)
    room = _room_corner()
    poses = [se2(0.0, 0.0, 0.0), se2(20.0, 0.0, 0.0), se2(0.3, 0.1, 0.05)]
    # the twin is the same room 20 m along x: seen from 20 m along x, it is the same scan
    scans = [_as_scan(_scan(room, se2(0.0, 0.0, 0.0), rng)) for _ in range(2)]
    scans.append(_as_scan(_scan(room, poses[2], rng)))
    config = LaserBayesConfig(icp_place_ratio=place_ratio)
    odometry = OdometryRecord(config)
    previous = None
    for pose in poses:  # driven 0 -> 20 m -> back to the room
        moved = np.zeros(2) if previous is None else pose[:2, 2] - previous[:2, 2]
        odometry.add(pose, moved, float(np.linalg.norm(moved)))
        previous = pose
    targets = IcpTargets(scans, poses)
    return verify_groups(config, odometry, targets, scan_points(scans[2]), [[0], [1]], 2, 2)


def test_place_test_rejects_a_match_whose_twin_elsewhere_fits_as_well():
    found = _twin_rooms(0.0)
    # without the test: the room aligns, its twin is excluded by the odometry (20 m off)
    assert found[1] is None and found[0] is not None and found[0][0] == 0
    assert np.allclose(found[0][1].T_target_source[:2, 2], [0.3, 0.1], atol=0.05)
    # with it: the twin fits as well at a pose the odometry excludes, so the room is not unique
    assert _twin_rooms(0.8) == [None, None]


def _tracked(**options):
    """tracked_alignment of a query in the room corner onto the scan 0.3 m behind it, from 5 cm off
    the truth, and the unscreened run onto the same target; the target scan keeps only x > 0,
    so a fifth of the query has no match."""
    from loopgraph.frontend.laser.alignment import tracked_alignment
    from loopgraph.frontend.scan_matching import icp_2d_targets

    rng = np.random.default_rng(4)
    poses = [se2(0.0, 0.0, 0.0), se2(0.3, 0.1, 0.05)]
    seen = [_scan(_room_corner(), pose, rng) for pose in poses]
    scans = [_as_scan(seen[0][seen[0][:, 0] > 0.0]), _as_scan(seen[1])]
    config = LaserBayesConfig(**options)
    odometry = OdometryRecord(config)
    for pose in poses:
        odometry.add(pose, np.zeros(2), 0.0)
    targets = IcpTargets(scans, poses)
    start = se2(0.35, 0.05, 0.04)
    query = scan_points(scans[1])
    found = tracked_alignment(config, odometry, targets, query, [(0, start)], 1, 1)
    alone = icp_2d_targets(
        query, [targets.scan(0)], start[None], [0], inlier_distance=config.icp_inlier_distance
    )
    return found, alone[0]


def _same(a, b):
    """IcpResults equal bit for bit."""
    return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in a.__dataclass_fields__)


def test_track_fraction_screen_stops_only_runs_below_it():
    found, alone = _tracked()  # off by default: the run as the batch alone runs it
    assert found is not None and found[0] == 0 and _same(found[1], alone)
    assert found[1].iterations > 12 and 0.7 < found[1].inlier_fraction < 0.9
    screened = _tracked(track_fraction_screen=[[12, 0.45], [16, 0.45], [20, 0.5]])[0]  # passes it
    assert screened[0] == 0 and screened[2] == found[2] and _same(screened[1], found[1])
    assert _tracked(track_fraction_screen=[[12, 0.95]])[0] is None  # stopped at iteration 12
    with pytest.raises(ValueError, match="track_fraction_screen"):
        LaserBayesConfig(track_fraction_screen=[[12]])
