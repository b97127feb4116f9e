"""Point-to-line ICP on 2-D scans: recovers a known motion, reports failures."""

import numpy as np
import pytest

from loopgraph.frontend.geometry import relative, se2, se2_params
from loopgraph.frontend.laser.verification import translation_condition
from loopgraph.frontend.scan_matching import icp_2d, icp_2d_batch, icp_2d_multistart, scan_points
from loopgraph.frontend.types import LaserScan


def _room(n=400, seed=0):
    """Points on the walls of an L-shaped room with a pillar, shape (n, 2)."""
    rng = np.random.default_rng(seed)
    t = rng.random(n)
    side = rng.integers(0, 5, n)
    pts = np.where(
        side[:, None] == 0,
        np.c_[t * 8 - 4, np.full(n, -3.0)],
        np.where(
            side[:, None] == 1,
            np.c_[np.full(n, 4.0), t * 6 - 3],
            np.where(
                side[:, None] == 2,
                np.c_[t * 8 - 4, np.full(n, 3.0)],
                np.where(side[:, None] == 3, np.c_[np.full(n, -4.0), t * 6 - 3], np.c_[1 + t, 1 + t * 0.5]),
            ),
        ),
    )
    return pts + rng.normal(0, 0.005, pts.shape)


def test_recovers_known_motion_with_information():
    target = _room()
    T_true = se2(0.3, -0.2, 0.1)
    source = (_room(seed=1) - T_true[:2, 2]) @ T_true[:2, :2]  # source = T^-1 target
    res = icp_2d(source, target)
    assert res.converged and res.inlier_fraction > 0.95 and res.rmse < 0.02
    np.testing.assert_allclose(se2_params(res.T_target_source), [0.3, -0.2, 0.1], atol=0.01)
    assert res.information.shape == (3, 3) and np.all(np.linalg.eigvalsh(res.information) > 0)


def test_unrelated_scans_fail_the_fitness():
    rng = np.random.default_rng(3)
    res = icp_2d(rng.random((300, 2)) * 20, _room())
    assert not (res.converged and res.inlier_fraction > 0.75 and res.rmse < 0.06)


def test_too_few_points_is_a_failure_and_scan_points_drops_no_returns():
    assert not icp_2d(np.zeros((3, 2)), _room()).converged
    scan = LaserScan(np.array([1.0, 30.0, 2.0]), np.array([0.0, 0.5, np.pi / 2]), 30.0)
    np.testing.assert_allclose(scan_points(scan), [[1.0, 0.0], [0.0, 2.0]], atol=1e-12)


def test_multistart_recovers_a_rotation_beyond_single_start_reach():
    target = _room()
    T_true = se2(0.2, 0.1, np.radians(75))  # single-start ICP falls into the -15 deg basin
    source = (_room(seed=1) - T_true[:2, 2]) @ T_true[:2, :2]
    single = icp_2d(source, target)
    assert not np.allclose(se2_params(single.T_target_source), se2_params(T_true), atol=0.02)
    res = icp_2d_multistart(source, target, np.radians([0, 30, -30, 60, -60]))
    assert res.converged and res.inlier_fraction > 0.95
    np.testing.assert_allclose(se2_params(res.T_target_source), se2_params(T_true), atol=0.01)
    with pytest.raises(ValueError, match="start angle"):
        icp_2d_multistart(source, target, [])


def test_translation_condition_flags_a_corridor():
    rng = np.random.default_rng(5)
    t = rng.random(400) * 30 - 15
    walls = np.c_[t, np.where(np.arange(400) % 2 == 0, -1.0, 1.0)] + rng.normal(0, 0.005, (400, 2))
    corridor = icp_2d(walls, walls)
    room = icp_2d(_room(seed=1), _room())
    assert corridor.converged and room.converged
    assert translation_condition(corridor.information) > 50 > translation_condition(room.information)


def test_batch_runs_each_start_as_a_single_run_would():
    target = _room()
    T_true = se2(0.4, -0.3, np.radians(25))
    source = (_room(seed=2) - T_true[:2, 2]) @ T_true[:2, :2]
    starts = se2(np.zeros(4), np.zeros(4), np.radians([0.0, 20.0, -20.0, 40.0]))
    batch = icp_2d_batch(source, target, starts)
    for T0, res in zip(starts, batch, strict=True):
        single = icp_2d(source, target, T0)
        assert res.converged == single.converged and res.iterations == single.iterations
        np.testing.assert_allclose(res.T_target_source, single.T_target_source, atol=1e-12)
        assert res.inlier_fraction == single.inlier_fraction


def test_screen_stops_runs_far_from_a_fit_and_keeps_the_one_that_fits():
    target = _room()
    T_true = se2(0.2, 0.1, np.radians(30))
    source = (_room(seed=1) - T_true[:2, 2]) @ T_true[:2, :2]
    starts = se2(np.zeros(3), np.zeros(3), np.radians([30.0, 150.0, -120.0]))
    res = icp_2d_batch(source, target, starts, screen=((3, 0.3), (8, 0.4)), coarse_stride=4)
    assert res[0].converged and res[0].inlier_fraction > 0.95
    np.testing.assert_allclose(se2_params(res[0].T_target_source), se2_params(T_true), atol=0.01)
    assert not res[1].converged and not res[2].converged
    assert res[1].iterations <= 8 and res[2].iterations <= 8  # stopped by a screen, not the limit


@pytest.fixture(scope="module")
def aces(shared_data):
    from loopgraph.frontend.datasets.carmen_sequence import carmen_sequence

    return carmen_sequence(
        shared_data / "carmen" / "aces-corrected.log.gz", odometry="reference+noise", seed=0
    )


@pytest.mark.parametrize(
    "query, match",
    [(30, 28), (254, 1), (381, 291), (390, 331)],  # last three: revisits
)
def test_screened_matcher_recovers_the_reference_motion_of_real_scan_pairs(aces, query, match):
    """Real ACES scans; the corrected log poses are the reference (scan-matched, ~cm)."""
    frames = aces.frames
    T_ref = relative(frames[match].ground_truth, frames[query].ground_truth)
    assert np.linalg.norm(T_ref[:2, 2]) < 3.0
    res = icp_2d_multistart(
        scan_points(frames[query].scan),
        scan_points(frames[match].scan),
        np.radians([0.0, 20.0, -20.0, 40.0, -40.0]),
        screen=((3, 0.3), (8, 0.4)),
        coarse_stride=3,
    )
    assert res.converged and res.inlier_fraction >= 0.6
    err = se2_params(relative(T_ref, res.T_target_source))
    assert np.hypot(err[0], err[1]) < 0.15 and abs(err[2]) < 0.03
