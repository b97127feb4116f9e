"""Point-to-line ICP on 2-D scans: recovers a known motion, reports failures."""

import numpy as np
import pytest

from loopgraph.frontend.geometry import se2, se2_params
from loopgraph.frontend.laser.verification import translation_condition
from loopgraph.frontend.scan_matching import icp_2d, icp_2d_multistart, scan_points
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
