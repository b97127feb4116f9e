"""Metric loop poses from bearings (frontend.bow.relative_pose) and their use in sphere-tsidf."""

import numpy as np
import pytest

from loopgraph.frontend.bow.relative_pose import linear_pose, locate, place_points, triangulate
from loopgraph.frontend.datasets.synthetic import SyntheticConfig, render_panorama, route_poses
from loopgraph.frontend.geometry import relative, se2, se2_params
from loopgraph.frontend.methods import make_method
from loopgraph.frontend.types import Frame


def _scene(seed: int, count: int = 60) -> np.ndarray:
    """Points of a 4 m wide corridor around the origin, camera height 0 [m], shape (count, 3)."""
    rng = np.random.default_rng(seed)
    side = rng.choice([-2.0, 2.0], count)
    return np.stack(
        [rng.uniform(-6, 6, count), side + rng.normal(0, 0.1, count), rng.uniform(-1, 1.5, count)], 1
    )


def _bearings(points: np.ndarray, pose) -> np.ndarray:
    """Unit bearings of place-frame points seen from ``pose`` = (x, y, theta) of the viewer, shape (K, 3)."""
    x, y, theta = pose
    c, s = np.cos(theta), np.sin(theta)
    d = points - [x, y, 0.0]
    v = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], d[:, 2]], 1)
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_two_points_fix_the_pose_exactly():
    points = _scene(0)
    truth = np.array([0.3, -0.4, 0.7])
    b = _bearings(points, truth)
    np.testing.assert_allclose(linear_pose(points[:2], b[:2]), truth, atol=1e-9)
    np.testing.assert_allclose(linear_pose(points, b), truth, atol=1e-9)
    # turned all the way round: the sign of the null vector is chosen by the points being in front
    np.testing.assert_allclose(
        linear_pose(points, _bearings(points, [0.3, -0.4, 3.0])), [0.3, -0.4, 3.0], atol=1e-9
    )


def test_points_at_camera_height_still_give_the_scale():
    points = _scene(1)
    points[:, 2] = 0.0  # no elevation: the metric scale comes from the points' horizontal layout
    truth = np.array([-0.2, 0.25, -0.4])
    np.testing.assert_allclose(linear_pose(points, _bearings(points, truth)), truth, atol=1e-9)


def test_locate_survives_outliers_and_reports_a_fitting_covariance():
    rng = np.random.default_rng(2)
    points = _scene(2, 80)
    truth = np.array([0.35, 0.4, -0.3])
    b = _bearings(points, truth)
    noise = np.radians(0.05)
    b = b + rng.normal(0, noise, b.shape)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    wrong = rng.random(len(b)) < 0.4
    b[wrong] = rng.normal(size=(wrong.sum(), 3))
    b[wrong] /= np.linalg.norm(b[wrong], axis=1, keepdims=True)
    pose = locate(points, b, 1.0, 100, seed=0, min_inliers=8, sigma_floor_deg=0.01)
    assert pose is not None
    assert np.array_equal(pose.inliers[~wrong], np.ones((~wrong).sum(), bool))
    assert pose.inliers[wrong].sum() <= 2  # a random bearing may fall within 1 deg by chance
    error = se2_params(pose.T_place_query) - truth
    assert np.hypot(error[0], error[1]) < 0.01 and abs(error[2]) < np.radians(0.1)
    sigma = np.sqrt(np.diag(pose.covariance))
    assert np.all(np.abs(error) < 4 * sigma)  # the fit's covariance explains the error
    assert pose.rms_deg == pytest.approx(np.degrees(noise) * np.sqrt(2), rel=0.3)  # two tangent components


def test_locate_gives_up_on_too_few_points():
    points = _scene(3)
    b = _bearings(points, [0.1, 0.1, 0.1])
    assert locate(points[:5], b[:5], 1.0, 50, seed=0, min_inliers=8, sigma_floor_deg=0.1) is None
    random = np.random.default_rng(3).normal(size=b.shape)
    random /= np.linalg.norm(random, axis=1, keepdims=True)
    assert locate(points, random, 1.0, 50, seed=0, min_inliers=8, sigma_floor_deg=0.1) is None


def test_triangulation_keeps_points_in_front_with_parallax():
    points = _scene(4)
    T_0_1 = se2(0.7, 0.05, 0.1)
    b0, b1 = _bearings(points, [0, 0, 0]), _bearings(points, se2_params(T_0_1))
    found, parallax, error = triangulate(b0, b1, T_0_1)
    np.testing.assert_allclose(found, points, atol=1e-9)
    assert np.all(error < 1e-7) and np.all(parallax > 0)
    behind, _, _ = triangulate(b0, -b1, T_0_1)  # rays that meet behind a view: no point
    assert np.isnan(behind).all()
    # per feature the view of larger parallax, too little parallax in every view: none. The side
    # view's baseline is given 3 % long, so its points come out 3 % too far and show which view won.
    rows = np.arange(len(points))
    side = se2(0.0, 0.3, 0.0)
    b_side = _bearings(points, se2_params(side))
    views = [(rows, b0, b_side, se2(0.0, 0.309, 0.0)), (rows[:30], b0[:30], b1[:30], T_0_1)]
    kept = place_points(len(points), views, min_parallax_deg=2.0, max_error_deg=0.5)
    _, p_side, _ = triangulate(b0, b_side, side)
    p_far = np.where(rows < 30, parallax, 0.0)
    np.testing.assert_array_equal(np.isfinite(kept[:, 0]), np.maximum(p_side, p_far) >= np.radians(2.0))
    far = (p_far >= p_side) & (p_far >= np.radians(2.0))
    np.testing.assert_allclose(kept[far], points[far], atol=1e-9)
    near = ~far & np.isfinite(kept[:, 0])
    assert near.any() and far.any()
    np.testing.assert_allclose(kept[near], 1.03 * points[near], atol=1e-9)


def _frame(config, index, pose, odometry: bool) -> Frame:
    """The panorama at ``pose`` (x, y, theta), or random pixels without ``config``; odometry exact."""
    if config is None:
        image = np.random.default_rng(500 + index).integers(0, 256, size=(64, 256, 3), dtype=np.uint8)
    else:
        image = render_panorama(config, pose)
    return Frame(index, float(index), image, "equirectangular", odometry=se2(*pose) if odometry else None)


@pytest.mark.parametrize("odometry", [True, False])
def test_sphere_tsidf_gives_a_metric_pose_with_odometry_and_zero_translation_without(odometry):
    config = SyntheticConfig()
    route = route_poses(config)[:5]  # places 0..4 of one pass, 0.35 m apart, then 11 of noise
    x, y, theta = route[2]
    query = (x - 0.3 * np.sin(theta), y + 0.3 * np.cos(theta), theta + 0.5)  # 0.3 m to the left, turned
    method = make_method("sphere-tsidf", {"exclusion_window": 5})
    for k in range(16):
        method.observe(
            _frame(
                config if k < 5 else None, k, route[min(k, 4)] + [0.0, -0.35 * max(k - 4, 0), 0.0], odometry
            )
        )
    detection = method.observe(_frame(config, 16, query, odometry))
    assert detection.accepted and detection.accepted[0].match == 2
    best = detection.accepted[0]
    truth = se2_params(relative(se2(*route[2]), se2(*query)))
    measured = se2_params(best.T_match_query)
    if odometry:
        assert best.evidence["metric"] == 1.0
        assert np.hypot(*(measured - truth)[:2]) < 0.02 and abs(measured[2] - truth[2]) < 0.005
        sigma = np.sqrt(np.diag(np.linalg.inv(best.information)))  # the fit is tighter than the floors
        np.testing.assert_allclose(sigma, [0.05, 0.05, 0.01], rtol=0.05)
    else:
        assert best.evidence["metric"] == 0.0
        assert measured[:2] == pytest.approx([0.0, 0.0]) and measured[2] == pytest.approx(truth[2], abs=0.03)
        np.testing.assert_allclose(np.linalg.inv(best.information)[0, 0], method.config.translation_sigma**2)
