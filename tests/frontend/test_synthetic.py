"""The synthetic world: determinism, camera and laser geometry, drift, features, hard cases."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from loopgraph.frontend.datasets import synthetic as syn
from loopgraph.frontend.datasets import synthetic_render as render
from loopgraph.frontend.datasets.synthetic_plan import route_capacity
from loopgraph.frontend.geometry import se2_params, wrap_angle

SMALL = syn.SyntheticConfig(frames=12)
QUIET = dict(odometry_translation_noise=0.0, odometry_rotation_noise=0.0, heading_bias=0.0)


def ate(estimate: np.ndarray, truth: np.ndarray) -> float:
    """RMSE [m] of positions (N, 2) after the best rigid alignment (Kabsch, no scale)."""
    a, b = estimate - estimate.mean(0), truth - truth.mean(0)
    u, _, vt = np.linalg.svd(a.T @ b)
    d = np.diag([1.0, np.sign(np.linalg.det(u @ vt))])
    rotation = (u @ d @ vt).T
    return float(np.sqrt(np.mean(np.sum((a @ rotation.T - b) ** 2, axis=1))))


@pytest.fixture(scope="module")
def default_sequence():
    return syn.generate()


@pytest.mark.parametrize("field, value", [
    ("seed", -1), ("frames", 0), ("frames", 200_001), ("frames", 2.5), ("panorama_width", 4),
    ("beams", 2), ("max_range", 0.0), ("range_noise", -0.1), ("odometry_translation_noise", float("nan")),
    ("heading_bias", float("inf")), ("loop_radius", 0.0), ("loop_min_gap", 0), ("illumination_change", 1.0),
    ("occluders", -1), ("step", 0.0), ("seed", True),
])
def test_bad_config_values_are_rejected_by_name(field, value):
    with pytest.raises(ValueError, match=field):
        syn.SyntheticConfig(**{field: value})


def test_frames_are_deterministic_and_independent_of_order():
    first = syn.generate(SMALL).frames
    again = syn.generate(SMALL).frames
    late, early = again[7], again[3]  # render in another order
    for k, other in ((7, late), (3, early)):
        frame = first[k]
        assert np.array_equal(frame.image, other.image)
        assert np.array_equal(frame.scan.ranges, other.scan.ranges)
        assert np.array_equal(frame.odometry, other.odometry)
    prefix = syn.generate(dataclasses.replace(SMALL, frames=5)).frames[3]
    assert np.array_equal(prefix.image, early.image)
    np.testing.assert_array_equal(syn.odometry_poses(SMALL), syn.odometry_poses(syn.SyntheticConfig())[:12])


def test_another_seed_gives_other_noise_and_textures():
    a = syn.generate(SMALL).frames[4]
    b = syn.generate(dataclasses.replace(SMALL, seed=1)).frames[4]
    assert not np.array_equal(a.image, b.image)
    assert not np.array_equal(a.scan.ranges, b.scan.ranges)
    assert not np.array_equal(a.odometry, b.odometry)
    np.testing.assert_array_equal(a.ground_truth, b.ground_truth)  # the route is fixed


def test_shapes_dtypes_and_lazy_access(default_sequence):
    seq = default_sequence
    n = len(seq)
    assert n == syn.SyntheticConfig().frames == route_capacity(0.35)
    assert seq.sensors == ("image", "scan", "odometry", "ground_truth")
    assert seq.loop_truth.shape == (n, n) and seq.loop_truth.dtype == bool
    assert seq.provenance["generator"] == "loopgraph.synthetic" and seq.provenance["seed"] == 0
    assert all(seq.provenance[f.name] == getattr(syn.SyntheticConfig(), f.name)
               for f in dataclasses.fields(syn.SyntheticConfig))
    frame = seq.frames[-1]
    assert frame.index == n - 1 and frame.stamp == pytest.approx((n - 1) * syn.FRAME_PERIOD)
    assert frame.image.shape == (128, 512, 3) and frame.image.dtype == np.uint8
    assert frame.camera == "equirectangular"
    assert frame.scan.ranges.shape == (361,) and frame.scan.max_range == 15.0
    assert frame.scan.angles[0] == pytest.approx(-np.pi) and frame.scan.angles[-1] == pytest.approx(np.pi)
    assert frame.scan.angles[180] == pytest.approx(0.0)
    assert frame.odometry.shape == (3, 3) and frame.ground_truth.shape == (3, 3)
    np.testing.assert_array_equal(frame.ground_truth, syn.ground_truth_poses()[-1])
    np.testing.assert_array_equal(frame.odometry, syn.odometry_poses()[-1])
    np.testing.assert_array_equal(syn.odometry_poses()[0], np.eye(3))
    assert [f.index for f in seq.frames[2:7:2]] == [2, 4, 6]
    with pytest.raises(IndexError):
        seq.frames[n]
    with pytest.raises(TypeError):
        seq.frames["1"]


def test_poses_are_cheap_and_the_route_is_smooth_and_collision_free(monkeypatch):
    # cheap = no rendering (how fast rendering is, is bench_synthetic.py's business)
    def no_rendering(*args, **kwargs):
        raise AssertionError("poses must not render")

    monkeypatch.setattr(syn, "render_panorama", no_rendering)
    monkeypatch.setattr(syn, "render_scan", no_rendering)
    truth = syn.ground_truth_poses()
    syn.odometry_poses()
    xy = truth[:, :2, 2]
    steps = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    assert np.all(np.abs(steps - 0.35) < 0.01)
    turn = np.abs(wrap_angle(np.diff(se2_params(truth)[:, 2])))
    assert turn.max() < 0.6  # no heading jump: arcs at the corners
    world = syn.synthetic_world(0)
    assert render.wall_clearance(world, xy).min() > 0.3
    assert np.all(render.zone_index(world, xy) >= 0)


def test_column_convention_turning_left_shifts_content_to_higher_columns():
    config = syn.SyntheticConfig()
    w = config.panorama_width
    for x, y in ((6.0, 15.0), (11.6, 2.6), (20.3, 9.0)):
        ahead = syn.render_panorama(config, (x, y, 0.3)).astype(float)
        left = syn.render_panorama(config, (x, y, 0.3 + np.pi / 2)).astype(float)
        right_way = np.abs(left - np.roll(ahead, w // 4, axis=1)).mean()
        wrong_way = np.abs(left - np.roll(ahead, -w // 4, axis=1)).mean()
        assert right_way < 2.0 and wrong_way > 10.0 * right_way


def test_column_three_quarter_width_looks_left():
    world = syn.synthetic_world(0)
    pose = (6.0, 15.0, -np.pi / 2)  # facing south in the west corridor: left is east
    plain = render.render_view(world, pose, 512, 128).astype(float)
    pillar = render.render_view(world, pose, 512, 128, np.array([[6.8, 15.0, 0]])).astype(float)
    changed = np.flatnonzero(np.abs(pillar - plain).sum(axis=(0, 2)) > 0)
    assert changed.size > 10 and np.all(np.abs(changed - 384) < 40)


def test_laser_ranges_match_the_walls():
    config = syn.SyntheticConfig(range_noise=0.0)
    scan = syn.render_scan(config, (10.0, 2.0, np.pi))  # room A (x 9..14, y 0.4..4.8), facing west
    np.testing.assert_allclose(scan.ranges[[180, 270, 90, 0, 360]], [1.0, 1.6, 2.8, 4.0, 4.0], atol=1e-9)
    along = syn.render_scan(config, (6.0, 6.0, 0.0))  # 29 m of south corridor ahead: no return
    assert along.ranges[180] == config.max_range
    noisy = syn.generate(dataclasses.replace(SMALL, range_noise=0.05)).frames[2]
    clean = syn.render_scan(config, noisy.ground_truth, noisy.stamp).ranges
    inside = clean < config.max_range - 0.5
    assert 0.03 < np.std(noisy.scan.ranges[inside] - clean[inside]) < 0.07


def test_odometry_drifts_with_default_noise_and_not_without():
    truth = syn.ground_truth_poses()[:, :2, 2]
    assert ate(syn.odometry_poses()[:, :2, 2], truth) > 1.0
    quiet = syn.SyntheticConfig(**QUIET)
    assert ate(syn.odometry_poses(quiet)[:, :2, 2], truth) < 0.05


def test_sift_finds_hundreds_of_keypoints(default_sequence):
    sift = cv2.SIFT_create()
    for k in (0, 120, 250, 400, 600):
        grey = cv2.cvtColor(default_sequence.frames[k].image, cv2.COLOR_RGB2GRAY)
        assert len(sift.detect(grey, None)) >= 200, k


def test_loop_truth_has_revisits_in_both_directions(default_sequence):
    truth = default_sequence.loop_truth
    config = syn.SyntheticConfig()
    query, match = np.nonzero(truth)
    assert np.all(query - match >= config.loop_min_gap)
    assert len(np.unique(query)) > 150
    heading = syn.route_poses(config)[:, 2]
    same = np.abs(wrap_angle(heading[query] - heading[match])) < np.pi / 2
    assert same.sum() > 100 and (~same).sum() > 100
    xy = syn.route_poses(config)[:, :2]
    assert np.all(np.linalg.norm(xy[query] - xy[match], axis=1) <= config.loop_radius)


def test_self_similar_copies_look_alike_but_are_not_loops(default_sequence):
    config = syn.SyntheticConfig()
    pairs = syn.self_similar_pairs(config)
    np.testing.assert_array_equal(pairs, syn.self_similar_pairs(default_sequence))
    assert len(pairs) > 100
    assert not default_sequence.loop_truth[pairs[:, 0], pairs[:, 1]].any()
    xy = syn.route_poses(config)[:, :2]
    assert np.all(np.linalg.norm(xy[pairs[:, 0]] - xy[pairs[:, 1]], axis=1) > 10.0)  # different places
    world = syn.synthetic_world(0)
    zones = {world.zones[z].name for z in render.zone_index(world, xy[np.unique(pairs)])}
    assert {"room-a", "room-b", "side-a", "side-b"} <= zones
    cases = (((11.6, 2.6), 17.0, 0.4), ((10.4, 1.5), 17.0, 2.0), ((6.0, 15.0), 28.0, 1.0))
    for (xa, ya), shift, heading in cases:
        a = syn.render_panorama(config, (xa, ya, heading)).astype(float)
        b = syn.render_panorama(config, (xa + shift, ya, heading)).astype(float)
        close = np.abs(a - b).max(axis=2) <= 8
        assert close.mean() > 0.85, (xa, ya)
        elsewhere = syn.render_panorama(config, (20.0, 10.0, heading)).astype(float)
        assert (np.abs(a - elsewhere).max(axis=2) <= 8).mean() < 0.5


def test_illumination_option_changes_brightness_deterministically():
    plain = syn.generate(SMALL).frames[8].image.astype(float)
    lit = syn.generate(dataclasses.replace(SMALL, illumination_change=0.5)).frames
    changed = lit[8].image.astype(float)
    assert abs(changed.mean() - plain.mean()) > 5.0
    again = syn.generate(dataclasses.replace(SMALL, illumination_change=0.5)).frames[8]
    np.testing.assert_array_equal(lit[8].image, again.image)
    gains = [syn.illumination(syn.SyntheticConfig(illumination_change=0.5), k)[0] for k in range(0, 600, 40)]
    assert max(gains) - min(gains) > 0.5


def test_occluders_appear_in_images_and_scans():
    config = syn.SyntheticConfig(occluders=20)
    states = syn.occluder_states(config, 10.0)
    assert states.shape == (20, 3)
    assert not np.array_equal(states, syn.occluder_states(config, 11.0))  # they walk
    world = syn.synthetic_world(0)
    assert render.wall_clearance(world, states[:, :2]).min() > render.OCCLUDER_RADIUS
    plain = syn.generate(syn.SyntheticConfig(frames=60)).frames
    crowded = syn.generate(syn.SyntheticConfig(frames=60, occluders=20)).frames
    image_changes = scan_changes = 0
    for k in range(0, 60, 6):
        a, b = plain[k], crowded[k]
        image_changes += np.abs(a.image.astype(int) - b.image).max(axis=2).__gt__(30).mean() > 0.002
        scan_changes += np.any(b.scan.ranges < a.scan.ranges - 0.5)
    assert image_changes >= 2 and scan_changes >= 2


def test_benchmark_script_writes_its_figures(tmp_path, capsys):
    path = Path(__file__).resolve().parents[2] / "scripts" / "bench_synthetic.py"
    spec = importlib.util.spec_from_file_location("bench_synthetic", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = tmp_path / "bench.json"
    assert bench.main(["--frames", "3", "--out", str(out)]) == 0
    figures = json.loads(out.read_text())
    assert figures["frames"] == 3 and figures["frame_fps"] > 0 and figures["panorama_fps"] > 0
    assert "frames/s" in capsys.readouterr().out


# --- long runs: the route driven lap after lap ------------------------------------------------


def test_long_run_keeps_the_first_lap_and_drives_the_route_back():
    lap = route_capacity(0.35)
    long = syn.SyntheticConfig(frames=3 * lap)
    truth = syn.route_poses(long)
    np.testing.assert_array_equal(truth[:lap], syn.route_poses(syn.SyntheticConfig()))
    # lap 2 is lap 1 backwards (first pose dropped), headings turned round
    back = truth[lap : 2 * lap - 1]
    np.testing.assert_allclose(back[:, :2], truth[lap - 2 :: -1, :2][: len(back)], atol=1e-12)
    turned = np.angle(np.exp(1j * (back[:, 2] - truth[lap - 2 :: -1, 2][: len(back)])))
    np.testing.assert_allclose(np.abs(turned), np.pi, atol=1e-9)
    steps = np.hypot(*np.diff(truth[:, :2], axis=0).T)
    assert steps.min() > 0.3 and steps.max() < 0.36  # continuous: no jump between laps
    # the first lap's odometry does not depend on the run's length; later laps get fresh noise
    odo = syn.odometry_poses(long)
    np.testing.assert_array_equal(odo[:lap], syn.odometry_poses(syn.SyntheticConfig()))
    first, second = np.diff(odo[: lap, :2, 2], axis=0), np.diff(odo[lap : 2 * lap, :2, 2], axis=0)
    assert not np.allclose(np.linalg.norm(first[::-1][: len(second) - 1], axis=1),
                           np.linalg.norm(second[: len(second) - 1], axis=1))  # fmt: skip


def test_long_run_loop_truth_counts_opposite_direction_revisits():
    lap = route_capacity(0.35)
    seq = syn.generate(syn.SyntheticConfig(frames=2 * lap))
    truth = seq.loop_truth
    assert truth.shape == (2 * lap, 2 * lap)
    # every frame of the backwards lap revisits a place of the first lap
    assert truth[lap + 50 :, :lap].any(axis=1).all()
    frame = seq.frames[lap + 100]
    assert frame.image.shape == (128, 512, 3) and frame.ground_truth is not None


def test_frames_beyond_the_limit_are_rejected():
    with pytest.raises(ValueError, match="frames must be an integer"):
        syn.SyntheticConfig(frames=syn.MAX_FRAMES + 1)
