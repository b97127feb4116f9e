"""Point-to-line ICP on 2-D scans: recovers a known motion, reports failures."""

import numpy as np
import pytest

from loopgraph.frontend.geometry import relative, se2, se2_params
from loopgraph.frontend.icp_multistart import icp_2d_multistart
from loopgraph.frontend.laser.verification import translation_condition
from loopgraph.frontend.scan_geometry import scan_points
from loopgraph.frontend.scan_matching import icp_2d, icp_2d_batch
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


def _same(a, b) -> bool:
    """Two IcpResults equal field by field, bit for bit."""
    return (
        np.array_equal(a.T_target_source, b.T_target_source)
        and np.array_equal(a.information, b.information)
        and (a.inlier_fraction, a.rmse, a.converged, a.iterations)
        == (b.inlier_fraction, b.rmse, b.converged, b.iterations)
    )


def _prepared(points):
    from scipy.spatial import cKDTree

    from loopgraph.frontend.scan_geometry import line_normals

    tree = cKDTree(points)
    return points, tree, line_normals(points, tree)


def test_runs_onto_several_targets_equal_each_target_alone_bit_for_bit():
    """One batch onto three targets (one too small to align) gives what each target's own batch gives,
    with the screens and the coarse points on. The first two are scans of the same room: their
    runs reach the same pose, and the duplicate test must not stop one target's for the other's."""
    from loopgraph.frontend.scan_matching import icp_2d_targets

    T_true = se2(0.2, 0.1, np.radians(30))
    source = (_room(seed=1) - T_true[:2, 2]) @ T_true[:2, :2]
    targets = [_prepared(_room()), _prepared(_room(seed=3)), _prepared(_room(seed=4)[:5])]
    starts = se2(np.zeros(4), np.zeros(4), np.radians([30.0, 32.0, 150.0, -120.0]))
    options = {"screen": ((3, 0.3), (8, 0.4)), "coarse_stride": 4}
    runs = np.repeat(np.arange(3), 4)
    together = icp_2d_targets(source, targets, np.tile(starts, (3, 1, 1)), runs, **options)
    alone = [
        r
        for points, tree, normals in targets
        for r in icp_2d_batch(source, points, starts, target_tree=tree, target_normals=normals, **options)
    ]
    assert all(_same(a, b) for a, b in zip(together, alone, strict=True))
    for first in (0, 4):  # onto either scan of the room: 30 and 32 deg reach one pose, one goes on
        kept = [r for r in together[first : first + 2] if r.converged]
        assert len(kept) == 1 and kept[0].inlier_fraction > 0.95
    assert not any(r.converged for r in together[8:]) and all(r.iterations == 0 for r in together[8:])


def test_multistart_onto_several_targets_keeps_what_multistart_keeps():
    from loopgraph.frontend.icp_multistart import icp_2d_multistart_targets

    T_true = se2(0.4, -0.3, np.radians(25))
    source = (_room(seed=2) - T_true[:2, 2]) @ T_true[:2, :2]
    targets = [_prepared(_room(seed=s)) for s in (0, 5, 6)]
    angles = np.radians([0.0, 20.0, -20.0, 40.0, -40.0])
    options = {"screen": ((3, 0.3), (8, 0.4)), "coarse_stride": 3}
    together = icp_2d_multistart_targets(source, targets, angles, **options)
    for (points, tree, normals), res in zip(targets, together, strict=True):
        alone = icp_2d_multistart(source, points, angles, target_tree=tree, target_normals=normals, **options)
        assert _same(res, alone)
        assert res.converged and res.inlier_fraction > 0.9
        np.testing.assert_allclose(se2_params(res.T_target_source), se2_params(T_true), atol=0.02)
    with pytest.raises(ValueError, match="start angle"):
        icp_2d_multistart_targets(source, targets, [])


def test_fraction_screen_stops_only_runs_below_the_fraction_not_duplicates():
    """The inlier screen alone: runs that fit go on exactly as unscreened (two of them at one pose
    both: no duplicate test), a run far from a fit stops at the screen's iteration."""
    target = _room()
    T_true = se2(0.2, 0.1, np.radians(30))
    source = (_room(seed=1) - T_true[:2, 2]) @ T_true[:2, :2]
    starts = se2(np.zeros(3), np.zeros(3), np.radians([30.0, 32.0, 150.0]))
    free = icp_2d_batch(source, target, starts)
    screened = icp_2d_batch(source, target, starts, fraction_screen=((5, 0.4),))
    assert _same(screened[0], free[0]) and _same(screened[1], free[1])
    assert screened[0].converged and screened[1].converged and screened[1].inlier_fraction > 0.95
    assert free[2].iterations > 5 and not screened[2].converged and screened[2].iterations == 5
    # with the duplicate test (screen) the 32 deg run stops at the 30 deg run's pose
    both = icp_2d_batch(source, target, starts, screen=((5, 0.4),))
    assert sum(r.converged for r in both[:2]) == 1
