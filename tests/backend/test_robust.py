"""Robust options on a small seeded graph with planted wrong loops: exact accept / reject per option."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from backend.gtsam_adapter import BASE_OPTIONS, ROBUST_OPTIONS, SWITCH_PRIOR_SIGMA, optimize
from backend.pose_graph import Constraint, PoseGraph
from frontend.geometry import relative, se2_exp, se2_to_se3, se3_exp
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
    return ate(optimize(s.graph, "none").poses, s.truth)


def test_option_names() -> None:
    assert BASE_OPTIONS == ("none", "huber", "cauchy", "gnc", "gnc-gm", "dcs", "switchable")
    assert ROBUST_OPTIONS == BASE_OPTIONS + tuple("pcm+" + b for b in BASE_OPTIONS)
    with pytest.raises(ValueError, match="unknown robust option"):
        optimize(scenario(planted=()).graph, "pcm+pcm+gnc")


ROBUST_WINNERS = ("dcs", "switchable", "gnc", "gnc-gm") + tuple("pcm+" + b for b in BASE_OPTIONS)


@pytest.mark.parametrize("robust", ROBUST_WINNERS)
def test_rejects_exactly_the_planted_loops(planted, clean_ate, robust) -> None:
    result = optimize(planted.graph, robust)
    np.testing.assert_array_equal(result.loop_accepted, ~planted.is_outlier)
    # DCS, switches and Geman-McClure also down-weight some correct loops a little
    assert ate(result.poses, planted.truth) < 2.0 * clean_ate
    assert np.all(result.loop_weights[planted.is_outlier] < 0.05)


@pytest.mark.parametrize("robust", ["none", "huber"])
def test_least_squares_and_huber_are_wrecked(planted, clean_ate, robust) -> None:
    result = optimize(planted.graph, robust)
    assert ate(result.poses, planted.truth) > 2.5 * clean_ate
    if robust == "none":
        assert result.loop_accepted.all() and np.all(result.loop_weights == 1.0)


def test_switch_values_follow_the_closed_form(planted) -> None:
    result = optimize(planted.graph, "switchable")
    # at the optimum each switch is belief / (1 + sigma^2 r^2)
    expected = 1.0 / (1.0 + SWITCH_PRIOR_SIGMA**2 * result.loop_residuals**2)
    np.testing.assert_allclose(result.loop_weights, expected, atol=2e-3)


def test_switch_prior_mean_is_the_belief(planted) -> None:
    doubtful = tuple(
        Constraint(c.i, c.j, c.T_i_j, c.information, c.kind, c.source, 0.5 if c.kind == "loop" else 1.0)
        for c in planted.graph.constraints
    )
    result = optimize(planted.graph.with_constraints(doubtful), "switchable")
    expected = 0.5 / (1.0 + SWITCH_PRIOR_SIGMA**2 * result.loop_residuals**2)
    np.testing.assert_allclose(result.loop_weights, expected, atol=2e-3)
    assert not result.loop_accepted[planted.is_outlier].any()


def test_dcs_weights_are_the_scale_formula(planted) -> None:
    result = optimize(planted.graph, "dcs", dcs_phi=2.0)
    r2 = result.loop_residuals**2
    np.testing.assert_allclose(result.loop_weights, np.minimum(1.0, 4.0 / (2.0 + r2)), rtol=1e-9)


def test_pcm_drops_are_reported_with_residuals(planted) -> None:
    result = optimize(planted.graph, "pcm+none")
    assert np.all(result.loop_weights[planted.is_outlier] == 0.0)
    assert np.all(result.loop_residuals[planted.is_outlier] > 10.0)
    keep = np.ones(len(planted.is_outlier), dtype=bool)
    given = optimize(planted.graph, "pcm+none", pcm_keep=keep)  # a given decision is used as is
    assert given.loop_accepted.all()


def test_3d_graph_with_planted_loops() -> None:
    s = scenario(dim=3)
    for robust in ("switchable", "pcm+gnc", "dcs"):
        result = optimize(s.graph, robust)
        np.testing.assert_array_equal(result.loop_accepted, ~s.is_outlier, err_msg=robust)


def test_clean_graph_keeps_every_loop() -> None:
    s = scenario(planted=())
    for robust in ROBUST_OPTIONS:
        assert optimize(s.graph, robust).loop_accepted.all(), robust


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
    from backend.graph_datasets import VERTIGO_GRAPHS, load_vertigo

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
    from backend.graph_datasets import read_edge3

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
    from backend.graph_datasets import load_wheel

    bench = load_wheel(
        "city10000",
        gtsam.findExampleDataFile("T1_city10000_04.txt"),
        gtsam.findExampleDataFile("ISAM2_GT_city10000.txt"),
    )
    assert len(bench.graph) == 10000 and len(bench.graph.loops) == 20687 - 9999
    assert bench.truth.shape == (10000, 3, 3)
