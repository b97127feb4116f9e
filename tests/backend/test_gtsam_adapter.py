"""GTSAM adapter: plain, M-estimator and GNC solves on seeded synthetic loops with planted outliers."""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np
import pytest

from loopgraph.backend import gtsam_adapter
from loopgraph.backend.config import ROBUST_OPTIONS
from loopgraph.backend.g2o import read_g2o
from loopgraph.backend.gtsam_adapter import optimize
from loopgraph.backend.gtsam_adapter.factors import build
from loopgraph.backend.gtsam_adapter.solvers import lm_params, solve_gnc
from loopgraph.backend.pose_graph import Constraint, PoseGraph
from loopgraph.backend.solve import solve_robust
from loopgraph.frontend.geometry import relative, se2, se2_exp, se2_to_se3, se3, se3_exp, so3_exp
from tests.backend.square_world import square_truth

# Simulated run: 2.5 laps of a 10 m square in 1 m steps (40 poses a lap), a loop every 4th pose
# of the second lap back to the first. Odometry noise is as stated in its information but has
# an unmodelled heading bias; the loops' stated sigma is twice their true noise (a front end
# reports conservative covariances), which keeps correct loops well inside the 99 % gate.
N_POSES, PER_LAP, LOOP_EVERY = 100, 40, 4
HEADING_BIAS = 0.005  # rad per step
ODOM_SIGMA = {2: np.array([0.05, 0.05, 0.01]), 3: np.array([0.005, 0.005, 0.01, 0.05, 0.05, 0.02])}
LOOP_NOISE = ODOM_SIGMA
LOOP_SIGMA = {d: 2.0 * s for d, s in ODOM_SIGMA.items()}
N_FALSE = 10
SEED = 0


@dataclass(frozen=True)
class Scenario:
    truth: np.ndarray  # (N, 3, 3) or (N, 4, 4)
    graph: PoseGraph
    n_true: int  # loops [0, n_true) are correct, the rest planted


def lift(truth2: np.ndarray) -> np.ndarray:
    """3D version: the square with a gentle height wave, the same at every lap."""
    T = se2_to_se3(truth2)
    T[:, 2, 3] = 0.5 * np.sin(2 * np.pi * np.arange(len(T)) / PER_LAP)
    return T


def _perturb(T: np.ndarray, xi: np.ndarray) -> np.ndarray:
    return T @ (se2_exp(xi) if T.shape == (3, 3) else se3_exp(xi))


def _bias(dim: int) -> np.ndarray:
    b = np.zeros(dim)
    b[2] = HEADING_BIAS  # theta for SE(2), rz for SE(3)
    return b


def simulate(seed: int = SEED, dim: int = 2, n_false: int = 0, noise: bool = True) -> Scenario:
    """Seeded odometry + correct loops (+ planted identity loops between far-apart poses)."""
    rng = np.random.default_rng(seed)
    truth = square_truth(N_POSES) if dim == 2 else lift(square_truth(N_POSES))
    d = 3 if dim == 2 else 6
    scale = 1.0 if noise else 0.0
    steps = [
        _perturb(relative(truth[k], truth[k + 1]), scale * (rng.normal(0, ODOM_SIGMA[dim]) + _bias(d)))
        for k in range(N_POSES - 1)
    ]
    odometry = [truth[0]]
    for step in steps:
        odometry.append(odometry[-1] @ step)
    odo_info = np.diag(ODOM_SIGMA[dim] ** -2.0)
    loop_info = np.diag(LOOP_SIGMA[dim] ** -2.0)
    constraints = [Constraint(k, k + 1, steps[k], odo_info, "odometry") for k in range(N_POSES - 1)]
    for i in range(0, N_POSES - PER_LAP, LOOP_EVERY):
        j = i + PER_LAP
        T = _perturb(relative(truth[i], truth[j]), scale * rng.normal(0, LOOP_NOISE[dim]))
        constraints.append(Constraint(i, j, T, loop_info, "loop", "true"))
    n_true = len(constraints) - (N_POSES - 1)
    planted: set[tuple[int, int]] = set()
    while len(planted) < n_false:
        i, j = sorted(int(v) for v in rng.integers(0, N_POSES, 2))
        if np.linalg.norm(truth[i][:-1, -1] - truth[j][:-1, -1]) > 5.0:
            planted.add((i, j))
    eye = np.eye(dim + 1)
    constraints += [Constraint(i, j, eye, loop_info, "loop", "planted") for i, j in sorted(planted)]
    return Scenario(truth, PoseGraph(np.stack(odometry), tuple(constraints)), n_true)


def ate(poses: np.ndarray, truth: np.ndarray) -> float:
    """Position RMSE [m] after the rigid (rotation + translation) alignment that minimises it."""
    p, q = poses[:, :-1, -1], truth[:, :-1, -1]
    p0, q0 = p - p.mean(0), q - q.mean(0)
    u, _, vt = np.linalg.svd(q0.T @ p0)
    flip = np.ones(len(u))
    flip[-1] = np.sign(np.linalg.det(u @ vt))
    R = u @ np.diag(flip) @ vt
    return float(np.sqrt(np.mean(np.sum((p0 @ R.T - q0) ** 2, axis=1))))


@pytest.fixture(scope="module")
def clean2d() -> tuple[Scenario, float, float]:
    s = simulate()
    return s, ate(s.graph.poses, s.truth), ate(optimize(s.graph, "none").poses, s.truth)


@pytest.fixture(scope="module")
def outliers2d() -> Scenario:
    return simulate(n_false=N_FALSE)


def test_ate_helper_ignores_rigid_motion() -> None:
    truth = square_truth(N_POSES)
    moved = se2(3.0, -2.0, 0.7) @ truth
    assert ate(moved, truth) < 1e-12
    assert ate(lift(truth), lift(truth)) < 1e-12


def test_plain_solve_halves_odometry_ate(clean2d) -> None:
    s, ate_odometry, ate_solved = clean2d
    # measured: odometry 1.125 m, solved 0.092 m
    assert ate_solved * 2.0 <= ate_odometry
    result = optimize(s.graph, "none")
    assert result.poses.shape == (N_POSES, 3, 3)
    assert result.loop_weights.tolist() == [1.0] * s.n_true
    assert result.loop_accepted.all()
    assert result.final_error < result.initial_error
    assert result.iterations > 0 and result.seconds > 0.0 and result.robust == "none"


def test_planted_loops_wreck_plain_solve(clean2d, outliers2d) -> None:
    _, _, ate_clean = clean2d
    result = optimize(outliers2d.graph, "none")
    # measured: 4.11 m against 0.092 m clean
    assert ate(result.poses, outliers2d.truth) > 1.0
    assert ate(result.poses, outliers2d.truth) > 10.0 * ate_clean


def test_gnc_rejects_exactly_the_planted_loops(clean2d, outliers2d) -> None:
    _, _, ate_clean = clean2d
    result = optimize(outliers2d.graph, "gnc")
    n_true = outliers2d.n_true
    # exact for this seed and, measured, for seeds 0-19 in 2D and 3D
    assert result.loop_accepted.tolist() == [True] * n_true + [False] * N_FALSE
    assert np.all(result.loop_weights[:n_true] > 0.5) and np.all(result.loop_weights[n_true:] < 0.5)
    # measured: the clean solve's ATE (0.092 m) to < 0.1 mm
    assert abs(ate(result.poses, outliers2d.truth) - ate_clean) < 0.01
    assert result.iterations > 0  # GNC outer iterations, read from gtsam's summary


def test_gnc_geman_mcclure_rejects_the_planted_loops(clean2d, outliers2d) -> None:
    _, _, ate_clean = clean2d
    result = optimize(outliers2d.graph, "gnc-gm")
    n_true = outliers2d.n_true
    assert not result.loop_accepted[n_true:].any()
    # GM's weight (c^2 / (c^2 + e))^2 passes 0.5 only for e < 0.41 c^2, so a correct loop can drop
    # just below it: measured, one of 15 in 4 of seeds 0-19
    assert result.loop_accepted[:n_true].sum() >= n_true - 1
    assert abs(ate(result.poses, outliers2d.truth) - ate_clean) < 0.01


@pytest.mark.parametrize("robust", ["huber", "cauchy"])
def test_m_estimators_report_kernel_weights(outliers2d, robust) -> None:
    result = optimize(outliers2d.graph, robust)
    n_true = outliers2d.n_true
    w = result.loop_weights
    assert w.shape == (n_true + N_FALSE,) and np.all((w > 0.0) & (w <= 1.0))
    assert np.array_equal(result.loop_accepted, w >= 0.5)
    assert not result.loop_accepted[n_true:].any()
    assert w[n_true:].mean() < w[:n_true].mean()
    if robust == "cauchy":  # measured: exact for seeds 0-19; Huber keeps planted loops' pull (ATE ~0.6 m)
        assert result.loop_accepted[:n_true].all()
    # The reported weight is the kernel's weight of the loop's whitened error norm.
    k = gtsam_adapter.kernel_width(3)
    r = result.loop_residuals
    expected = 1.0 / (1.0 + (r / k) ** 2) if robust == "cauchy" else np.minimum(1.0, k / r)
    np.testing.assert_allclose(w, expected, rtol=1e-12)


def test_known_inlier_odometry_is_never_down_weighted(outliers2d) -> None:
    problem = build(outliers2d.graph, "gnc", 1.0)
    lm = lm_params(100, 1e-6)
    _, _, weights = solve_gnc(problem, "gnc", lm, 0.99)
    inliers = list(problem.inlier_index)
    assert len(inliers) == N_POSES  # 99 odometry + the anchor prior
    assert np.all(weights[inliers] == 1.0)


def test_gnc_thresholds_are_chi_square_costs(outliers2d) -> None:
    # What setInlierCostThresholdsAtProbability sets, measured: 0.5 * chi2.ppf(p, dim) per factor.
    problem = build(outliers2d.graph, "gnc", 1.0)
    optimizer = gtsam.GncLMOptimizer(problem.solve, problem.initial, gtsam.GncLMParams())
    optimizer.setInlierCostThresholdsAtProbability(0.99)
    np.testing.assert_allclose(optimizer.getInlierCostThresholds(), 0.5 * 11.344866730144373, rtol=1e-9)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("robust", ROBUST_OPTIONS)
def test_consistent_graph_has_zero_residuals(dim, robust) -> None:
    s = simulate(dim=dim, noise=False)
    result = solve_robust(s.graph, robust)
    np.testing.assert_allclose(result.poses, s.truth, atol=1e-8)
    assert np.all(result.loop_residuals < 1e-6)
    assert result.final_error < 1e-10
    assert result.loop_accepted.all()


def test_3d_lifted_loop_with_planted_outliers() -> None:
    clean, dirty = simulate(dim=3), simulate(dim=3, n_false=N_FALSE)
    plain = optimize(clean.graph, "none")
    ate_odometry, ate_clean = ate(clean.graph.poses, clean.truth), ate(plain.poses, clean.truth)
    # measured: odometry 0.805 m, solved 0.094 m; with the planted loops 3.94 m
    assert plain.poses.shape == (N_POSES, 4, 4)
    assert 2.0 * ate_clean <= ate_odometry
    wrecked = optimize(dirty.graph, "none")
    assert ate(wrecked.poses, dirty.truth) > 10.0 * ate_clean
    robust = optimize(dirty.graph, "gnc")
    assert robust.loop_accepted.tolist() == [True] * dirty.n_true + [False] * N_FALSE
    assert abs(ate(robust.poses, dirty.truth) - ate_clean) < 0.01


def test_matches_gtsam_on_shipped_3d_dataset() -> None:
    path = gtsam.findExampleDataFile("pose3example-grid.txt")
    ours = optimize(read_g2o(path), "none", relative_error_tol=1e-10)
    factors, values = gtsam.readG2o(path, True)
    first = values.atPose3(0)
    anchor = gtsam.noiseModel.Isotropic.Sigma(6, gtsam_adapter.ANCHOR_SIGMA)
    factors.add(gtsam.PriorFactorPose3(0, first, anchor))
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-10)
    theirs = gtsam.LevenbergMarquardtOptimizer(factors, values, params).optimize()
    expected = np.stack([theirs.atPose3(k).matrix() for k in range(values.size())])
    np.testing.assert_allclose(ours.poses, expected, atol=1e-6)
    assert ours.final_error == pytest.approx(factors.error(theirs), rel=1e-6)


def test_belief_scales_loop_information_for_least_squares(clean2d) -> None:
    s, _, _ = clean2d
    doubtful = [c if c.kind != "loop" else Constraint(c.i, c.j, c.T_i_j, c.information, "loop", "x", 0.25)
                for c in s.graph.constraints]
    scaled = [c if c.kind != "loop" else Constraint(c.i, c.j, c.T_i_j, 0.25 * c.information, "loop", "x")
              for c in s.graph.constraints]
    a = optimize(s.graph.with_constraints(doubtful), "none")
    b = optimize(s.graph.with_constraints(scaled), "none")
    np.testing.assert_allclose(a.poses, b.poses, atol=1e-9)
    # residuals and errors use the stated information, so they differ from the scaled graph's
    np.testing.assert_allclose(a.loop_residuals, 2.0 * b.loop_residuals, rtol=1e-9)
    # GNC ignores belief
    g = optimize(s.graph.with_constraints(doubtful), "gnc")
    np.testing.assert_allclose(g.poses, optimize(s.graph, "gnc").poses, atol=1e-9)


def test_prior_replaces_the_anchor() -> None:
    truth = square_truth(5)
    info = np.eye(3) * 1e4
    cons = [Constraint(k, k + 1, relative(truth[k], truth[k + 1]), info, "odometry") for k in range(4)]
    target = se2(1.0, 2.0, 0.3)
    cons.append(Constraint(2, 2, target, info * 1e4, "prior", "gps"))
    result = optimize(PoseGraph(truth, tuple(cons)), "gnc")
    np.testing.assert_allclose(result.poses[2], target, atol=1e-6)
    np.testing.assert_allclose(
        relative(result.poses[0], result.poses[4]), relative(truth[0], truth[4]), atol=1e-6
    )
    assert result.loop_weights.shape == (0,) and result.loop_residuals.shape == (0,)


def test_single_node_graph() -> None:
    pose = se3(so3_exp(np.array([0.1, 0.2, 0.3])), np.array([1.0, 2.0, 3.0]))
    result = optimize(PoseGraph(pose[None], ()), "huber")
    np.testing.assert_allclose(result.poses[0], pose, atol=1e-12)


def test_bad_input_is_refused(clean2d) -> None:
    s, _, _ = clean2d
    with pytest.raises(ValueError, match="none, huber, cauchy, gnc, gnc-gm"):
        optimize(s.graph, "ransac")
    with pytest.raises(ValueError, match="zero nodes"):
        optimize(PoseGraph(np.zeros((0, 3, 3)), ()), "none")
    with pytest.raises(ValueError, match="not connected"):
        optimize(PoseGraph(square_truth(3), (s.graph.constraints[0],)), "none")
    singular = Constraint(0, 1, s.graph.constraints[0].T_i_j, np.diag([1.0, 1.0, 0.0]), "odometry")
    with pytest.raises(ValueError, match="positive definite"):
        optimize(PoseGraph(square_truth(2), (singular,)), "none")
