"""Method ds-cluster and its parts: eq. 4 on real panoramas, subclusters, odometry evidence, twins."""

import dataclasses
import logging

import numpy as np
import pytest

from loopgraph.frontend.datasets.synthetic import SyntheticConfig, render_frame
from loopgraph.frontend.descriptors.visual_distance import sift_features, visual_distance
from loopgraph.frontend.evidence.odometry import odometry_mass, path_lengths
from loopgraph.frontend.geometry import se2
from loopgraph.frontend.methods import make_method
from loopgraph.frontend.methods.base import models_frame
from loopgraph.frontend.methods.ds_cluster import medoid, subclusters
from loopgraph.frontend.types import Frame


def test_rotated_panorama_gives_its_rotation_and_a_small_distance():
    image = render_frame(SyntheticConfig(), 120).image
    width = image.shape[1]
    turned = np.roll(image, 64, axis=1)  # the robot turned 45 deg counter-clockwise
    a, b = sift_features(turned), sift_features(image)
    vd = visual_distance(a, b)
    assert vd.matches > 50
    assert vd.alignment == pytest.approx(2 * np.pi * 64 / width, abs=0.01)
    assert vd.distance < 0.1
    other = sift_features(render_frame(SyntheticConfig(), 20).image)  # another room
    assert visual_distance(other, b).distance > 10 * max(vd.distance, 0.05)


def test_subclusters_split_on_path_gaps_and_medoid_is_central():
    parts = subclusters(np.array([3, 4, 6, 40, 41, 90]), max_gap=2)
    assert [p.tolist() for p in parts] == [[3, 4, 6], [40, 41], [90]]
    d = np.array([[0, 1, 4], [1, 0, 1], [4, 1, 0]], dtype=float)
    assert medoid(d) == 1


def test_odometry_mass_and_path_lengths():
    assert odometry_mass(0.0, 50.0).ignorance == pytest.approx(1.0)
    far = odometry_mass(20.0, 50.0, drift_rate=0.15, weight=0.9)  # sigma 7.5 m
    assert far[{"notH"}] == pytest.approx(0.9 * (1 - np.exp(-0.5 * (20 / 7.5) ** 2)))
    assert far[{"H"}] == 0.0
    np.testing.assert_allclose(path_lengths(np.array([[0, 0], [3, 4], [3, 5]])), [0, 5, 6])


def _frame(index, place, x):
    rng = np.random.default_rng(2000 + place)
    image = rng.integers(0, 256, size=(64, 256, 3), dtype=np.uint8)
    return Frame(index, 0.5 * index, image=image, camera="equirectangular", odometry=se2(x, 0.0, 0.0))


@pytest.mark.parametrize(
    "shortlist",
    [{}, {"shortlist": 40, "shortlist_index": "fs"}, {"shortlist": 10, "shortlist_index": "words"}],
    ids=["default", "fs-40", "words-10"],
)
def test_revisit_is_accepted_and_a_twin_far_away_by_odometry_is_not(shortlist):
    # places 0..59 along x; a revisit of places 5..12 where odometry agrees, then the same images
    # again (a twin of the stretch) 40 m further on by odometry. With the word shortlist each query
    # is measured against 10 of its 60-120 earlier frames only, and they must be the right ones
    frames = [_frame(i, p, 0.3 * p) for i, p in enumerate(range(60))]
    frames += [_frame(60 + k, p, 0.3 * p) for k, p in enumerate(range(5, 13))]
    frames += [_frame(68 + k, 100 + k, 18.0 + 0.3 * k) for k in range(52)]  # new places
    frames += [_frame(120 + k, p, 40.0 + 0.3 * p) for k, p in enumerate(range(30, 38))]  # the twin
    method = make_method("ds-cluster", {"max_features": 200, **shortlist})
    for f in frames:
        method.observe(f)
    accepted = {(h.query, h.match) for h in method.finish()}
    if shortlist.get("shortlist_index") == "words":
        c = method.config
        measured = sum(min(k, c.shortlist + c.path_window) for k in range(len(frames)))
        assert method.pairs_measured == measured < len(frames) * (len(frames) - 1) // 4
    assert accepted and all(60 <= q < 68 and q - m == 55 for q, m in accepted)
    twins = [h for h in method.hypotheses if h.query >= 120]
    assert twins and all(h.score < method.config.support_threshold for h in twins)
    assert all(h.evidence["ds_before_h"] > 0.5 for h in twins)  # they look alike: images say H


def test_a_pinhole_frame_gets_one_warning_and_fusion_does_not_run_the_method_on_it(caplog):
    logger = "loopgraph.frontend.methods.ds_cluster"
    method = make_method("ds-cluster", {"max_features": 100})
    panoramas = [_frame(i, i % 3, 0.3 * i) for i in range(4)]
    with caplog.at_level(logging.WARNING, logger=logger):
        for f in panoramas:
            method.observe(f)
    assert [r for r in caplog.records if r.name == logger] == []
    assert all(models_frame(method, f) for f in panoramas)
    method.reset()
    pinhole = [dataclasses.replace(f, camera="pinhole") for f in panoramas]
    with caplog.at_level(logging.WARNING, logger=logger):
        for f in pinhole:
            method.observe(f)  # it still answers
    warnings = [r.getMessage() for r in caplog.records if r.name == logger]
    assert len(warnings) == 1 and "equirectangular" in warnings[0] and "'pinhole'" in warnings[0]
    assert not any(models_frame(method, f) for f in pinhole)


def test_an_unknown_shortlist_index_is_refused():
    with pytest.raises(ValueError, match="shortlist_index must be one of fs, words"):
        make_method("ds-cluster", {"shortlist_index": "bow"})


@pytest.mark.parametrize("metric", [True, False])
def test_a_revisit_driven_to_the_side_gets_its_metric_pose(metric):
    # frames 5-14 and their revisit 220-226 of the synthetic world (seed 0), odometry exact: the
    # revisit is driven 0.4-1.0 m beside the first pass, which the zero translation misses (a query
    # farther than ``max_metric_distance``, 1 m, keeps the fallback: 221 -> 9, 1.04 m)
    config = SyntheticConfig()
    frames = [render_frame(config, i) for i in [*range(5, 15), *range(220, 227)]]
    frames = [dataclasses.replace(f, odometry=f.ground_truth) for f in frames]
    method = make_method("ds-cluster", {"metric": metric})
    best = {}
    for f in frames:
        detection = method.observe(f)
        if detection.accepted:
            best[f.index] = detection.accepted[0]
    truth = {f.index: f.ground_truth for f in frames}
    checked = 0
    for q, h in best.items():
        T_true = np.linalg.inv(truth[h.match]) @ truth[q]
        apart = np.hypot(*T_true[:2, 2])
        if not 0.4 <= apart < 1.0:
            continue
        checked += 1
        if metric:
            assert h.evidence["metric"] == 1.0
            assert np.hypot(*(h.T_match_query[:2, 2] - T_true[:2, 2])) < 0.03 < apart
            assert h.information[0, 0] > 1.0 / 0.3**2  # tighter than the place radius
        else:
            assert h.evidence["metric"] == 0.0 and np.allclose(h.T_match_query[:2, 2], 0.0)
    assert checked >= 2
