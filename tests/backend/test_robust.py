"""Robust options on a small seeded graph with planted wrong loops: exact accept / reject per option."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from loopgraph.backend.config import BASE_OPTIONS, ROBUST_OPTIONS, SINGLE_SOLVE_OPTIONS
from loopgraph.backend.gtsam_adapter import SWITCH_PRIOR_SIGMA
from loopgraph.backend.pose_graph import Constraint, PoseGraph
from loopgraph.backend.solve import solve_robust
from loopgraph.frontend.geometry import relative, se2_exp, se2_to_se3, se3_exp
from tests.backend.square_world import square_truth

# Two and a half laps of a 10 m square in 1 m steps; a loop every 4th pose of laps 2+ back to
# lap 1. Odometry has a heading bias the information does not state; loop sigmas are twice
# their true noise. Planted loops: identity measurements between poses on opposite sides.
N, LAP, EVERY = 100, 40, 4
ODOM_SIGMA = np.array([0.02, 0.02, 0.002])
LOOP_SIGMA = np.array([0.1, 0.1, 0.02])
PLANTED = ((5, 27), (12, 71), (33, 90), (18, 64), (2, 55))


@dataclass(frozen=True)
class Scenario:
    truth: np.ndarray
    graph: PoseGraph
    is_outlier: np.ndarray  # (L,) bool, graph.loops order


def scenario(seed: int = 0, planted=PLANTED, dim: int = 2, bias: float = 0.0) -> Scenario:
    """Seeded odometry, correct loops and the planted wrong ones (SE(2), or SE(3) on z = 0)."""
    rng = np.random.default_rng(seed)
    truth = square_truth(N)
    bias = np.array([0.0, 0.0, bias])
    steps = [
        relative(truth[k], truth[k + 1]) @ se2_exp(rng.normal(0, ODOM_SIGMA) + bias) for k in range(N - 1)
    ]
    loops = [(i, i + LAP * m) for m in (1, 2) for i in range(0, N - LAP * m, EVERY)]
    measured = [relative(truth[i], truth[j]) @ se2_exp(rng.normal(0, LOOP_SIGMA / 2)) for i, j in loops]
    measured += [np.eye(3)] * len(planted)
    odo_info, loop_info = np.diag(ODOM_SIGMA**-2.0), np.diag(LOOP_SIGMA**-2.0)
    if dim == 3:
        truth, steps, measured = (
            se2_to_se3(truth),
            list(se2_to_se3(np.stack(steps))),
            list(se2_to_se3(np.stack(measured))),
        )
        odo_info = np.diag(np.r_[1e4, 1e4, ODOM_SIGMA[2] ** -2.0, ODOM_SIGMA[:2] ** -2.0, 1e4])
        loop_info = np.diag(np.r_[1e4, 1e4, LOOP_SIGMA[2] ** -2.0, LOOP_SIGMA[:2] ** -2.0, 1e4])
    odometry = [truth[0]]
    for step in steps:
        odometry.append(odometry[-1] @ step)
    constraints = [Constraint(k, k + 1, steps[k], odo_info, "odometry") for k in range(N - 1)]
    constraints += [
        Constraint(i, j, Z, loop_info, "loop")
        for (i, j), Z in zip(loops + list(planted), measured, strict=True)
    ]
    is_outlier = np.r_[np.zeros(len(loops), bool), np.ones(len(planted), bool)]
    return Scenario(truth, PoseGraph(np.stack(odometry), tuple(constraints)), is_outlier)


def ate(poses: np.ndarray, truth: np.ndarray) -> float:
    """Position RMSE [m] after aligning the first poses (both graphs start at the truth)."""
    d = poses.shape[1] - 1
    return float(np.sqrt(np.mean(np.sum((poses[:, :d, d] - truth[:, :d, d]) ** 2, axis=1))))


@pytest.fixture(scope="module")
def planted() -> Scenario:
    return scenario()


@pytest.fixture(scope="module")
def clean_ate() -> float:
    s = scenario(planted=())
    return ate(solve_robust(s.graph, "none").poses, s.truth)


def test_option_names() -> None:
    assert SINGLE_SOLVE_OPTIONS == ("none", "huber", "cauchy", "gnc", "gnc-gm", "dcs", "switchable")
    assert BASE_OPTIONS == SINGLE_SOLVE_OPTIONS + ("staged",)
    assert ROBUST_OPTIONS == BASE_OPTIONS + tuple("pcm+" + b for b in BASE_OPTIONS)
    with pytest.raises(ValueError, match="unknown robust option"):
        solve_robust(scenario(planted=()).graph, "pcm+pcm+gnc")


ROBUST_WINNERS = ("staged", "dcs", "switchable", "gnc", "gnc-gm") + tuple("pcm+" + b for b in BASE_OPTIONS)


@pytest.mark.parametrize("robust", ROBUST_WINNERS)
def test_rejects_exactly_the_planted_loops(planted, clean_ate, robust) -> None:
    result = solve_robust(planted.graph, robust)
    np.testing.assert_array_equal(result.loop_accepted, ~planted.is_outlier)
    # DCS, switches and Geman-McClure also down-weight some correct loops a little
    assert ate(result.poses, planted.truth) < 2.0 * clean_ate
    assert np.all(result.loop_weights[planted.is_outlier] < 0.05)


@pytest.mark.parametrize("robust", ["none", "huber"])
def test_least_squares_and_huber_are_wrecked(planted, clean_ate, robust) -> None:
    result = solve_robust(planted.graph, robust)
    assert ate(result.poses, planted.truth) > 2.5 * clean_ate
    if robust == "none":
        assert result.loop_accepted.all() and np.all(result.loop_weights == 1.0)


def test_switch_values_follow_the_closed_form(planted) -> None:
    result = solve_robust(planted.graph, "switchable")
    # at the optimum each switch is belief / (1 + sigma^2 r^2)
    expected = 1.0 / (1.0 + SWITCH_PRIOR_SIGMA**2 * result.loop_residuals**2)
    np.testing.assert_allclose(result.loop_weights, expected, atol=2e-3)


def test_switch_prior_mean_is_the_belief(planted) -> None:
    doubtful = tuple(
        Constraint(c.i, c.j, c.T_i_j, c.information, c.kind, c.source, 0.5 if c.kind == "loop" else 1.0)
        for c in planted.graph.constraints
    )
    result = solve_robust(planted.graph.with_constraints(doubtful), "switchable")
    expected = 0.5 / (1.0 + SWITCH_PRIOR_SIGMA**2 * result.loop_residuals**2)
    np.testing.assert_allclose(result.loop_weights, expected, atol=2e-3)
    assert not result.loop_accepted[planted.is_outlier].any()


def test_dcs_weights_are_the_scale_formula(planted) -> None:
    result = solve_robust(planted.graph, "dcs", dcs_phi=2.0)
    r2 = result.loop_residuals**2
    np.testing.assert_allclose(result.loop_weights, np.minimum(1.0, 4.0 / (2.0 + r2)), rtol=1e-9)


def test_pcm_drops_are_reported_with_residuals(planted) -> None:
    result = solve_robust(planted.graph, "pcm+none")
    assert np.all(result.loop_weights[planted.is_outlier] == 0.0)
    assert np.all(result.loop_residuals[planted.is_outlier] > 10.0)
    keep = np.ones(len(planted.is_outlier), dtype=bool)
    given = solve_robust(planted.graph, "pcm+none", keep=keep)  # a given decision is used as is
    assert given.loop_accepted.all()


def test_3d_graph_with_planted_loops() -> None:
    s = scenario(dim=3)
    for robust in ("staged", "switchable", "pcm+gnc", "dcs"):
        result = solve_robust(s.graph, robust)
        np.testing.assert_array_equal(result.loop_accepted, ~s.is_outlier, err_msg=robust)


def test_clean_graph_keeps_every_loop() -> None:
    s = scenario(planted=())
    for robust in ROBUST_OPTIONS:
        assert solve_robust(s.graph, robust).loop_accepted.all(), robust


# --- the switchable factor and the Python-driven LM that solves it ------------------------------


def _switch_values(Ti: np.ndarray, Tj: np.ndarray, s: float):
    import gtsam

    from loopgraph.backend.gtsam_adapter.factors import to_gtsam

    values = gtsam.Values()
    values.insert(0, to_gtsam(Ti))
    values.insert(1, to_gtsam(Tj))
    values.insert(gtsam.symbol("s", 0), np.array([s]))
    return values


# (Ti, Tj, Z) in SE(2) as (x, y, theta): generic, headings either side of +-pi, a between error
# near +-pi, an exactly consistent loop, and a small error.
SE2_CASES = [
    ((1.0, 2.0, 0.3), (4.0, -1.0, 2.0), (2.5, -3.0, 1.2)),
    ((0.5, -1.0, np.pi - 1e-3), (3.0, 2.0, -np.pi + 2e-3), (1.0, 0.5, 0.1)),
    ((0.0, 0.0, 0.0), (1.0, 1.0, 3.1), (1.0, 1.0, -3.1)),
    ((-2.0, 1.0, -np.pi + 1e-9), (2.0, 3.0, np.pi - 1e-9), (-4.0, -2.0, 0.0)),
    ((1.0, 2.0, 0.3), (4.0, -1.0, 2.0), (2.2 + 1e-3, -3.3, 1.7 - 2e-3)),
]


@pytest.mark.parametrize(("pi", "pj", "z"), SE2_CASES)
def test_switchable_factor_linearises_as_a_scaled_between_factor(pi, pj, z) -> None:
    """Whitened Jacobians: s * J_between for the poses, the between error for s; and they are
    the numerical derivatives (right perturbation) of the whitened error."""
    import gtsam

    from loopgraph.backend.gtsam_adapter.factors import _switchable, to_gtsam
    from loopgraph.frontend.geometry import se2

    Ti, Tj, Z, s = se2(*pi), se2(*pj), se2(*z), 0.7
    info = np.array([[40.0, 5.0, 1.0], [5.0, 30.0, -2.0], [1.0, -2.0, 900.0]])
    key = gtsam.symbol("s", 0)
    c = Constraint(0, 1, Z, info, "loop")
    factor = _switchable(c, gtsam.noiseModel.Gaussian.Information(info), key)
    values = _switch_values(Ti, Tj, s)
    A, b = factor.linearize(values).jacobian()
    between = gtsam.BetweenFactorPose2(0, 1, to_gtsam(Z), gtsam.noiseModel.Unit.Create(3))
    Ab, bb = between.linearize(values).jacobian()
    R = np.linalg.cholesky(info).T  # whitening: R^T R = information
    np.testing.assert_allclose(A[:, :6], R @ (s * Ab), atol=1e-9)
    np.testing.assert_allclose(A[:, 6:], R @ -bb[:, None], atol=1e-9)
    np.testing.assert_allclose(b, R @ (s * bb), atol=1e-9)

    def whitened(v) -> np.ndarray:
        return R @ factor.unwhitenedError(v)

    h, numeric = 1e-6, np.zeros((3, 7))
    for col in range(7):
        step = np.zeros(7)
        step[col] = h
        plus, minus = values.retract(_delta(values, step)), values.retract(_delta(values, -step))
        numeric[:, col] = (whitened(plus) - whitened(minus)) / (2 * h)
    np.testing.assert_allclose(A, numeric, atol=1e-6 * max(1.0, np.abs(A).max()))


def _delta(values, step: np.ndarray):
    import gtsam

    delta = gtsam.VectorValues()
    delta.insert(0, step[:3])
    delta.insert(1, step[3:6])
    delta.insert(gtsam.symbol("s", 0), step[6:])
    return delta


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("max_iterations", [3, 100])
def test_python_lm_is_gtsams_lm(dim, max_iterations) -> None:
    """``_python_lm`` takes gtsam's steps: same iterations, same values to the last bits."""
    import gtsam

    from loopgraph.backend.gtsam_adapter.batch import _poses
    from loopgraph.backend.gtsam_adapter.factors import build
    from loopgraph.backend.gtsam_adapter.solvers import _python_lm, lm_params

    s = scenario(dim=dim)
    problem = build(s.graph, "switchable", 1.0)
    lm = lm_params(max_iterations, 1e-6)
    ours, ours_iterations = _python_lm(problem.solve, problem.initial, lm)
    optimizer = gtsam.LevenbergMarquardtOptimizer(problem.solve, problem.initial, lm)
    theirs = optimizer.optimize()
    assert ours_iterations == optimizer.iterations() > 0
    assert ours_iterations <= max_iterations
    dim_pose = 3 if dim == 2 else 4
    np.testing.assert_allclose(_poses(ours, N, dim_pose), _poses(theirs, N, dim_pose), rtol=0, atol=1e-12)
    switches = [(ours.atVector(k)[0], theirs.atVector(k)[0]) for k in problem.switch_keys]
    np.testing.assert_allclose(*np.array(switches).T, rtol=0, atol=1e-12)
    assert problem.solve.error(ours) == pytest.approx(problem.solve.error(theirs), rel=1e-12)


def test_python_lm_on_a_consistent_graph_stops_as_gtsam_does() -> None:
    import gtsam

    from loopgraph.backend.gtsam_adapter.factors import build
    from loopgraph.backend.gtsam_adapter.solvers import _python_lm, lm_params

    s = scenario(planted=())
    exact = tuple(
        Constraint(c.i, c.j, relative(s.truth[c.i], s.truth[c.j]), c.information, c.kind)
        for c in s.graph.constraints
    )
    problem = build(PoseGraph(s.truth, exact), "switchable", 1.0)
    lm = lm_params(100, 1e-6)
    values, iterations = _python_lm(problem.solve, problem.initial, lm)
    optimizer = gtsam.LevenbergMarquardtOptimizer(problem.solve, problem.initial, lm)
    optimizer.optimize()
    # the error is round-off (~1e-28), the first step changes it by less than 1e-6 of itself
    assert iterations == optimizer.iterations() == 0
    assert problem.solve.error(values) < 1e-20


def test_python_lm_refuses_settings_it_does_not_implement() -> None:
    from loopgraph.backend.gtsam_adapter.factors import build
    from loopgraph.backend.gtsam_adapter.solvers import _python_lm, lm_params

    problem = build(scenario(planted=()).graph, "switchable", 1.0)
    lm = lm_params(10, 1e-6)
    lm.setDiagonalDamping(True)
    with pytest.raises(ValueError, match="default damping"):
        _python_lm(problem.solve, problem.initial, lm)


def test_se3_helper_is_consistent() -> None:
    T = se3_exp(np.array([0.1, -0.2, 0.3, 1.0, 2.0, 3.0]))
    np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-12)


# --- benchmark graphs and their ground truth (real data) -----------------------------------


@pytest.mark.parametrize(
    ("name", "edges"),
    [
        ("manhattan", "manhattan/manhattanOlson3500_edges_groundTruth.dat"),
        ("ring", "ring/groundtruth_edges.txt"),
        ("ringCity", "ringCity/groundtruth_edges.txt"),
    ],
)
def test_vertigo_truth_is_in_vertex_order(shared_data, name, edges) -> None:
    """True poses k must be g2o vertex k: their relative poses reproduce the true edges."""
    from loopgraph.backend.graph_datasets import VERTIGO_GRAPHS, load_vertigo

    root = shared_data / "posegraphs"
    bench = load_vertigo(name, root)
    g2o_lines = (root / VERTIGO_GRAPHS[name][0]).read_text().splitlines()
    ids = [int(line.split()[1]) for line in g2o_lines if line.startswith("VERTEX")]
    assert ids == list(range(len(bench.graph)))  # file order = id order = truth line order
    table = np.loadtxt(root / edges, usecols=(0, 1, 2, 3, 4))
    i, j = table[:, 0].astype(int), table[:, 1].astype(int)
    rel = np.stack([relative(bench.truth[a], bench.truth[b]) for a, b in zip(i, j, strict=True)])
    np.testing.assert_allclose(rel[:, :2, 2], table[:, 2:4], atol=1e-4)
    heading = np.arctan2(rel[:, 1, 0], rel[:, 0, 0])
    np.testing.assert_allclose(np.angle(np.exp(1j * (heading - table[:, 4]))), 0.0, atol=1e-4)


def test_sphere2500_reads_as_gtsam_reads_it() -> None:
    gtsam = pytest.importorskip("gtsam")
    from loopgraph.backend.graph_datasets import read_edge3

    path = gtsam.findExampleDataFile("sphere2500.txt")
    graph = read_edge3(path)
    factors, _ = gtsam.readG2o(path, True)
    assert len(graph) == 2500 and factors.size() == len(graph.constraints)
    for k in (0, 1, 2500, 3000, factors.size() - 1):
        f, c = factors.at(k), graph.constraints[k]
        assert tuple(f.keys()) == (c.i, c.j)
        np.testing.assert_allclose(f.measured().matrix(), c.T_i_j, atol=1e-9)
        R = f.noiseModel().R()
        np.testing.assert_allclose(R.T @ R, c.information, rtol=1e-9)


def test_city10000_graph_and_truth() -> None:
    gtsam = pytest.importorskip("gtsam")
    from loopgraph.backend.graph_datasets import load_wheel

    bench = load_wheel(
        "city10000",
        gtsam.findExampleDataFile("T1_city10000_04.txt"),
        gtsam.findExampleDataFile("ISAM2_GT_city10000.txt"),
    )
    assert len(bench.graph) == 10000 and len(bench.graph.loops) == 20687 - 9999
    assert bench.truth.shape == (10000, 3, 3)
