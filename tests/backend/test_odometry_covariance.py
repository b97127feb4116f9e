"""The odometry covariance ``process`` states: the motion model's, propagated to the increment."""

from __future__ import annotations

import numpy as np
import pytest

from loopgraph.backend.config import BackendConfig
from loopgraph.backend.odometry_covariance import increment_covariances, motion_covariances, odometry_noise
from loopgraph.backend.pipeline import build_and_solve
from loopgraph.backend.pose_graph import build_pose_graph
from loopgraph.eval.run_config import run_config_from_mapping
from loopgraph.frontend.config import ConfigError
from loopgraph.frontend.datasets.odometry_noise import (
    OdometryNoise,
    reference_plus_noise,
    sample_motion_model,
)
from loopgraph.frontend.geometry import relative, se2, se2_exp, se2_log, se2_to_se3
from loopgraph.frontend.types import LoopHypothesis
from tests.backend.square_world import square_truth

ALPHAS = (0.04, 0.03, 0.05, 0.02)
FLOORS = (0.001, 0.002, 0.0005)
NO_FLOOR = (0.0, 0.0, 0.0)


def test_pure_translation_is_the_model_along_the_heading():
    t = 1.5
    a1, a2, a3, a4 = ALPHAS
    cov = motion_covariances(np.array([[t, 0.0, 0.0]]), ALPHAS, NO_FLOOR)[0]
    # rot1 = rot2 = 0: trans noise along x; each rotation's noise (alpha2 t) turns the end
    rot = (a2 * t) ** 2
    expected = np.array([[(a3 * t) ** 2, 0.0, 0.0], [0.0, t**2 * rot, t * rot], [0.0, t * rot, 2 * rot]])
    np.testing.assert_allclose(cov, expected, rtol=1e-12, atol=1e-15)
    # a longer step is less certain in every component, and y/theta stay correlated
    longer = motion_covariances(np.array([[2 * t, 0.0, 0.0]]), ALPHAS, NO_FLOOR)[0]
    assert np.all(np.diag(longer) > np.diag(cov)) and longer[1, 2] > 0


def test_pure_rotation_grows_with_the_angle_and_has_no_drift_term():
    a1, _, _, a4 = ALPHAS
    for phi in (0.2, 0.8, 1.4):
        turn = np.array([[0.0, 0.0, phi]])
        cov = motion_covariances(turn, ALPHAS, NO_FLOOR, heading_drift=0.01, drift_length=50)[0]
        # below min_translation: rot1 = 0, rot2 = phi; the drift term needs translation
        assert cov[2, 2] == pytest.approx((a1 * phi) ** 2, rel=1e-12)
        assert np.trace(cov[:2, :2]) == pytest.approx((a4 * phi) ** 2, rel=1e-12)
        assert cov[0, 2] == cov[1, 2] == 0.0


def test_zero_motion_keeps_the_floor_and_a_finite_information():
    cov = motion_covariances(np.zeros((1, 3)), ALPHAS, FLOORS, heading_drift=0.003, drift_length=100)[0]
    np.testing.assert_array_equal(cov, np.diag(np.square(FLOORS)))
    standing = np.repeat(np.eye(3)[None], 4, axis=0)
    graph = build_pose_graph(standing, increment_covariances(standing, ALPHAS, FLOORS), [])
    info = graph.constraints[0].information
    np.testing.assert_allclose(info, np.diag(1 / np.square(FLOORS)), rtol=1e-12)


def test_heading_drift_adds_a_random_walk_of_the_drift_over_the_drift_length():
    increments = np.array([[0.4, 0.1, 0.2], [1.0, 0.0, -0.5]])
    plain = motion_covariances(increments, ALPHAS, FLOORS)
    drifting = motion_covariances(increments, ALPHAS, FLOORS, heading_drift=0.003, drift_length=200)
    added = drifting - plain
    trans = np.hypot(increments[:, 0], increments[:, 1])
    np.testing.assert_allclose(added[:, 2, 2], 0.003**2 * 200 * trans, rtol=1e-12)
    added[:, 2, 2] = 0
    np.testing.assert_array_equal(added, 0.0)


@pytest.mark.parametrize("increment", [(0.6, 0.25, 1.2), (1.0, 0.0, 0.0), (-0.3, 0.1, 2.5), (0.0, 0.0, -0.9)])
def test_matches_a_monte_carlo_sample_of_the_motion_model(increment):
    n = 40_000
    noise = OdometryNoise(*ALPHAS, heading_bias=0.0, scale_bias=0.0)
    dx, dy, dtheta = (np.full(n, v) for v in increment)
    rot1, trans, rot2 = sample_motion_model(dx, dy, dtheta, noise, np.random.default_rng(7))
    zeros = np.zeros(n)
    drawn = se2(zeros, zeros, rot1) @ se2(trans, zeros, zeros) @ se2(zeros, zeros, rot2)
    true = se2(*(np.array([v]) for v in increment))
    if np.hypot(*increment[:2]) < noise.min_translation:  # a turn in place: rot1 = 0, rot2 = the turn
        true = se2(np.zeros(1), np.zeros(1), np.array([increment[2]]))
    xi = se2_log(relative(np.broadcast_to(true, drawn.shape), drawn))  # GTSAM's right perturbation
    sample = np.cov(xi.T)
    model = motion_covariances(np.array([increment]), ALPHAS, NO_FLOOR)[0]
    # sampling error of a covariance entry: sqrt((S_ii S_jj + S_ij^2) / n); 5 of them, plus 2 %
    # for the linearisation (the model is first order in the noise)
    d = np.sqrt(np.diag(model))
    tolerance = 5 * np.sqrt((np.outer(d, d) ** 2 + model**2) / n) + 0.02 * np.outer(d, d)
    assert np.all(np.abs(sample - model) <= tolerance), (sample, model)


def test_config_chooses_motion_or_fixed_and_se3_keeps_fixed_sigmas():
    truth = np.stack([se2(np.array([0.5 * k]), np.zeros(1), np.array([0.1 * k]))[0] for k in range(5)])
    motion = odometry_noise(truth, BackendConfig())
    assert motion.shape == (4, 3, 3) and np.all(np.linalg.eigvalsh(motion) > 0)
    fixed = odometry_noise(truth, BackendConfig(odometry_noise="fixed", odometry_sigmas=(0.1, 0.2, 0.03)))
    np.testing.assert_array_equal(fixed, [0.1, 0.2, 0.03])
    mcl = odometry_noise(truth, BackendConfig(solver="mcl"))  # its particle spread was measured so
    np.testing.assert_array_equal(mcl, [0.02, 0.02, 0.01])
    spatial = se2_to_se3(truth)
    sigmas = odometry_noise(spatial, BackendConfig())
    np.testing.assert_array_equal(sigmas, [0.01, 0.01, 0.01, 0.02, 0.02, 0.02])
    graph = build_pose_graph(spatial, sigmas, [])
    assert graph.dim == 6 and graph.constraints[0].information.shape == (6, 6)


@pytest.mark.parametrize(
    ("backend", "message"),
    [
        ({"odometry_noise": "gaussian"}, "unknown odometry_noise 'gaussian'; choose one of motion, fixed"),
        ({"odometry_alphas": [0.1, 0.1]}, "odometry_alphas must be 4 numbers"),
        ({"odometry_alphas": [0.1, -0.1, 0.1, 0.1]}, "each finite and >= 0"),
        (
            {"odometry_floor_sigmas": [0.0, 0.01, 0.01]},
            "odometry_floor_sigmas must be 3 numbers, each positive",
        ),
        ({"odometry_heading_drift": "fast"}, "odometry_heading_drift must be a finite number >= 0"),
        ({"odometry_drift_length": -5}, "odometry_drift_length must be a finite number >= 0"),
    ],
)
def test_a_bad_odometry_noise_value_is_a_clear_config_error(backend, message):
    with pytest.raises(ConfigError, match="backend") as raised:
        run_config_from_mapping({"backend": backend})
    assert message in str(raised.value)


def _biased_laps(seed: int) -> tuple[np.ndarray, np.ndarray, list[LoopHypothesis]]:
    """Two and a half laps of a 30 m square (1 m steps) with CARMEN's ``reference+noise`` odometry
    (heading bias 0.003 rad/m, scale bias 1 %), and 16 correct loops 120 and 240 m apart."""
    rng = np.random.default_rng(seed)
    truth = square_truth(300, 30.0)
    odometry = reference_plus_noise(truth, OdometryNoise(), seed)
    sigma = np.array([0.05, 0.05, 0.01])
    loops = [
        LoopHypothesis(i + 120 * m, i, 0.9, "test", {}, relative(truth[i], truth[i + 120 * m]) @ se2_exp(
            rng.normal(0, sigma)), np.diag(1 / sigma**2))
        for m in (1, 2) for i in range(0, 300 - 120 * m, 15)
    ]  # fmt: skip
    return truth, odometry, loops


def test_staged_keeps_long_loops_over_biased_odometry_that_fixed_sigmas_reject():
    from scipy.stats import chi2

    from loopgraph.backend.gtsam_adapter import optimize

    gate = float(chi2.ppf(0.99, 3))
    dcs_kept = {"fixed": [], "motion": []}
    for seed in range(6):
        truth, odometry, loops = _biased_laps(seed)
        for noise in dcs_kept:
            config = BackendConfig(odometry_noise=noise)
            graph, result, _ = build_and_solve(odometry, loops, np.arange(len(truth), dtype=float), config)
            assert result.loop_accepted.all(), (seed, noise)  # staged keeps them either way (step 3a)
            rms = [
                np.sqrt(np.mean(np.sum((p[:, :2, 2] - truth[:, :2, 2]) ** 2, 1)))
                for p in (result.poses, odometry)
            ]
            assert rms[0] < 0.15 * rms[1], (seed, noise, rms)  # measured: at most 0.10
            # the stated noise decides whether DCS, started from dead reckoning, already keeps them
            graph = build_pose_graph(odometry, odometry_noise(odometry, config), loops)
            dcs_kept[noise].append(bool(optimize(graph, "dcs", dcs_phi=gate).loop_accepted.all()))
    # measured: DCS at the gate keeps them at 2 of the 6 seeds with fixed sigmas, 5 with the motion model
    assert all(m for f, m in zip(dcs_kept["fixed"], dcs_kept["motion"], strict=True) if f)
    assert sum(dcs_kept["motion"]) >= sum(dcs_kept["fixed"]) + 2
