"""The odometry heading bias ``process`` can estimate from the loops and take out of the odometry."""

from __future__ import annotations

import json

import numpy as np
import pytest

import loopgraph
from loopgraph.backend.config import BackendConfig
from loopgraph.backend.heading_bias import (
    correct_heading_bias,
    debiased_odometry,
    estimate_heading_bias,
    path_lengths,
)
from loopgraph.backend.odometry_covariance import odometry_noise
from loopgraph.backend.pipeline import build_and_solve
from loopgraph.backend.pose_graph import build_pose_graph, loop_constraints
from loopgraph.backend.solve import solve
from loopgraph.eval.run_config import run_config_from_mapping
from loopgraph.frontend.config import ConfigError
from loopgraph.frontend.datasets.odometry_noise import OdometryNoise, reference_plus_noise
from loopgraph.frontend.geometry import relative, se2, se2_exp, se2_to_se3
from loopgraph.frontend.types import LoopHypothesis
from tests.backend.square_world import square_truth

BIAS = 0.004
"""The injected heading bias [rad/m]."""


def _laps(
    seed: int, bias: float = BIAS, wrong: int = 10
) -> tuple[np.ndarray, np.ndarray, list[LoopHypothesis]]:
    """Three laps of a 30 m square (1 m steps), odometry with the motion model's noise and a heading
    bias ``bias`` (no scale bias), 21 correct loops 120 and 240 m apart and ``wrong`` random ones."""
    rng = np.random.default_rng(seed)
    truth = square_truth(360, 30.0)
    odometry = reference_plus_noise(truth, OdometryNoise(heading_bias=bias, scale_bias=0.0), seed)
    sigma = np.array([0.05, 0.05, 0.01])
    pairs = [(i, i + 120 * m) for m in (1, 2) for i in range(0, 360 - 120 * m, 17)]
    pairs += [tuple(sorted(rng.choice(360, 2, replace=False))) for _ in range(wrong)]
    loops = []
    for n, (i, j) in enumerate(pairs):
        T = relative(truth[i], truth[j]) @ se2_exp(rng.normal(0, sigma))
        if n >= len(pairs) - wrong:  # a wrong loop: some other pose
            T = se2(*rng.uniform([-10, -10, -np.pi], [10, 10, np.pi]))
        loops.append(LoopHypothesis(j, i, 0.9, "test", {}, T, np.diag(1 / sigma**2)))
    return truth, odometry, loops


def test_correcting_the_true_bias_gives_back_noise_free_biased_odometry_exactly():
    truth = square_truth(200, 20.0)
    noise = OdometryNoise(0.0, 0.0, 0.0, 0.0, heading_bias=BIAS, scale_bias=0.0)
    biased = reference_plus_noise(truth, noise, 0)
    assert np.abs(biased[-1, :2, 2] - truth[-1, :2, 2]).max() > 5.0  # the bias drifts the run
    np.testing.assert_allclose(correct_heading_bias(biased, BIAS), truth, atol=1e-9)
    np.testing.assert_array_equal(correct_heading_bias(biased, 0.0), biased)
    np.testing.assert_allclose(path_lengths(biased), np.arange(200.0), atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_injected_bias_is_recovered_despite_wrong_loops(seed):
    truth, odometry, hypotheses = _laps(seed)
    loops = tuple(loop_constraints(hypotheses))
    drawn = OdometryNoise()  # the heading random walk as the odometry was drawn
    alphas = (drawn.alpha1, drawn.alpha2, drawn.alpha3, drawn.alpha4)
    calibrated = BackendConfig(odometry_alphas=alphas, odometry_heading_drift=0.0)
    heading = odometry_noise(odometry, calibrated)[:, 2, 2]
    estimate = estimate_heading_bias(odometry, heading, loops, prior_sigma=0.01)
    # measured (seeds 0-2): 0.0033 rad/m, sigma 0.0004 (the loops share the odometry they close)
    assert abs(estimate.bias - BIAS) < 3 * estimate.sigma < 0.0015, (estimate.bias, estimate.sigma)
    assert estimate.inliers[:-10].all() and estimate.inliers[-10:].sum() <= 1
    # no loops: the prior
    empty = estimate_heading_bias(odometry, heading, (), 0.01)
    assert (empty.bias, empty.sigma) == (0.0, 0.01)


def test_staged_with_the_bias_estimated_ends_closer_to_the_truth():
    errors = {False: [], True: []}
    for seed in range(3):
        truth, odometry, loops = _laps(seed, bias=0.006)
        for on in errors:
            _, result, _ = build_and_solve(odometry, loops, np.arange(len(truth), dtype=float),
                                           BackendConfig(heading_bias=on))  # fmt: skip
            assert not result.loop_accepted[-10:].any()  # no wrong loop kept either way
            errors[on].append(np.sqrt(np.mean(np.sum((result.poses[:, :2, 2] - truth[:, :2, 2]) ** 2, 1))))
    # measured (seeds 0-2): RMS 0.336, 0.481, 0.200 m off; 0.174, 0.083, 0.174 m on
    assert np.mean(errors[True]) < 0.8 * np.mean(errors[False]), errors


def test_off_is_bit_identical_to_the_pose_graph_without_the_option():
    truth, odometry, loops = _laps(0)
    stamps = np.arange(len(truth), dtype=float)
    config = BackendConfig(heading_bias=False)
    graph, result, estimate = build_and_solve(odometry, loops, stamps, config)
    assert estimate is None
    plain = build_pose_graph(odometry, odometry_noise(odometry, config), loops, stamps)
    expected = solve(plain, config)
    np.testing.assert_array_equal(graph.poses, odometry)
    np.testing.assert_array_equal(result.poses, expected.poses)
    np.testing.assert_array_equal(result.loop_residuals, expected.loop_residuals)
    np.testing.assert_array_equal(result.loop_accepted, expected.loop_accepted)


def test_on_starts_from_the_corrected_odometry_with_the_estimate_folded_in():
    truth, odometry, loops = _laps(1)
    config = BackendConfig(heading_bias=True)
    graph, _, reported = build_and_solve(odometry, loops, np.arange(len(truth), dtype=float), config)
    corrected, noise, estimate = debiased_odometry(odometry, tuple(loop_constraints(loops)), config)
    assert (reported.bias, reported.sigma) == (estimate.bias, estimate.sigma)
    np.testing.assert_array_equal(graph.poses, corrected)
    np.testing.assert_array_equal(graph.poses, correct_heading_bias(odometry, estimate.bias))
    # the drift term (0.003 rad/m over 50 m) is replaced by the estimate's sigma over the whole path
    steps = np.hypot(*relative(odometry[:-1], odometry[1:])[:, :2, 2].T)
    undrifted = odometry_noise(corrected, BackendConfig(odometry_heading_drift=0.0))
    folded = estimate.sigma**2 * estimate.path_length * steps
    np.testing.assert_allclose(noise[:, 2, 2] - undrifted[:, 2, 2], folded, rtol=1e-9, atol=1e-15)


def test_se3_odometry_is_left_as_it_is():
    truth, odometry, loops = _laps(0)
    spatial = se2_to_se3(odometry)
    loops3 = [
        LoopHypothesis(h.query, h.match, h.score, h.method, {}, se2_to_se3(h.T_match_query), 100 * np.eye(6))
        for h in loops
    ]
    stamps = np.arange(len(truth), dtype=float)
    on = build_and_solve(spatial, loops3, stamps, BackendConfig(heading_bias=True))
    off = build_and_solve(spatial, loops3, stamps, BackendConfig(heading_bias=False))
    np.testing.assert_array_equal(on.result.poses, off.result.poses)
    assert on.heading_bias is None  # nothing was estimated


@pytest.mark.parametrize(
    ("backend", "message"),
    [
        ({"heading_bias": "yes"}, "heading_bias must be true or false"),
        ({"heading_bias_prior": 0.0}, "heading_bias_prior must be a positive number"),
        ({"heading_bias": True, "odometry_noise": "fixed"}, 'heading_bias needs odometry_noise = "motion"'),
    ],
)
def test_a_bad_heading_bias_value_is_a_clear_config_error(backend, message):
    with pytest.raises(ConfigError, match="backend") as raised:
        run_config_from_mapping({"backend": backend})
    assert message in str(raised.value)


def test_process_reports_the_estimate_it_took_out_in_metrics_json(tmp_path):
    config = {"method": {"name": "fs"}, "backend": {"heading_bias": True}}
    on = loopgraph.process("synthetic", config=config, dataset_options={"frames": 250}, out=tmp_path / "on")
    written = json.loads((on.out / "metrics.json").read_text())
    estimate = on.run.heading_bias
    assert estimate is not None and estimate.sigma > 0
    assert written["heading_bias_rad_per_m"] == estimate.bias
    assert written["heading_bias_sigma_rad_per_m"] == estimate.sigma
    fit = written["heading_bias_loops_fit"]
    assert 0 < fit == int(estimate.inliers.sum()) <= on.metrics["loops_proposed"]
    config["backend"]["heading_bias"] = False
    off = loopgraph.process("synthetic", config=config, dataset_options={"frames": 250})
    assert off.run.heading_bias is None and not any(k.startswith("heading_bias") for k in off.metrics)
