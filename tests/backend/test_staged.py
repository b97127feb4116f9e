"""The staged default from a dead-reckoned initial guess: wrong loops out, correct loops kept."""

from __future__ import annotations

import numpy as np
import pytest

from loopgraph.backend.config import BATCH_DEFAULT, STAGED, BackendConfig
from loopgraph.backend.local_support import local_support, neighbour_pairs
from loopgraph.backend.pose_graph import Constraint, PoseGraph
from loopgraph.backend.solve import solve, solve_incremental, solve_robust
from loopgraph.frontend.geometry import relative, se2, se2_exp
from tests.backend.square_world import square_truth

# Four laps of a 10 m square in 1 m steps; odometry noise as stated (sigma 0.03 m, 0.02 rad),
# so dead reckoning drifts by metres over the laps; a loop every 2nd pose of laps 2-4 back to
# each earlier lap; wrong loops between random poses with a look-alike measurement.
N, LAP = 160, 40
ODOM_SIGMA = np.array([0.03, 0.03, 0.02])
LOOP_SIGMA = np.array([0.05, 0.05, 0.01])


def drifting_world(seed: int, n_wrong: int) -> tuple[np.ndarray, PoseGraph, np.ndarray]:
    """Truth (N, 3, 3), the graph at its dead-reckoned odometry, and the wrong-loop mask (L,)."""
    rng = np.random.default_rng(seed)
    truth = square_truth(N)
    steps = [relative(truth[k], truth[k + 1]) @ se2_exp(rng.normal(0, ODOM_SIGMA)) for k in range(N - 1)]
    pairs = [(i, i + LAP * m) for m in (1, 2, 3) for i in range(0, N - LAP * m, 2)]
    measured = [relative(truth[i], truth[j]) @ se2_exp(rng.normal(0, LOOP_SIGMA)) for i, j in pairs]
    wrong: list[tuple[int, int]] = []
    while len(wrong) < n_wrong:
        i, j = sorted(int(x) for x in rng.integers(0, N, 2))
        if j - i >= 2:
            wrong.append((i, j))
    measured += [se2(*rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi)) for _ in wrong]
    odometry = [truth[0]]
    for step in steps:
        odometry.append(odometry[-1] @ step)
    odometry_information = np.diag(ODOM_SIGMA**-2.0)
    constraints = [Constraint(k, k + 1, steps[k], odometry_information, "odometry") for k in range(N - 1)]
    constraints += [
        Constraint(i, j, Z, np.diag(LOOP_SIGMA**-2.0), "loop")
        for (i, j), Z in zip(pairs + wrong, measured, strict=True)
    ]
    is_wrong = np.r_[np.zeros(len(pairs), bool), np.ones(len(wrong), bool)]
    return truth, PoseGraph(np.stack(odometry), tuple(constraints)), is_wrong


def ate(poses: np.ndarray, truth: np.ndarray) -> float:
    """Position RMSE [m] (both start at the truth's first pose)."""
    return float(np.sqrt(np.mean(np.sum((poses[:, :2, 2] - truth[:, :2, 2]) ** 2, axis=1))))


def test_staged_is_the_default() -> None:
    assert BATCH_DEFAULT == STAGED and BackendConfig().robust == STAGED
    assert BackendConfig(robust="pcm+staged").label == "pcm+staged"


@pytest.mark.parametrize("n_wrong", [10, 40])
def test_staged_keeps_exactly_the_correct_loops_from_dead_reckoning(n_wrong) -> None:
    truth, graph, is_wrong = drifting_world(0, n_wrong)
    _, clean_graph, _ = drifting_world(0, 0)
    clean = ate(solve_robust(clean_graph, "none").poses, truth)
    assert ate(graph.poses, truth) > 5 * clean  # the initial guess is far off
    result = solve_robust(graph, STAGED)
    np.testing.assert_array_equal(result.loop_accepted, ~is_wrong)
    assert ate(result.poses, truth) == pytest.approx(clean, rel=1e-3)
    assert result.robust == STAGED and np.all(result.loop_weights[is_wrong] == 0.0)


def test_dcs_with_the_papers_phi_drops_the_correct_loops_there() -> None:
    truth, graph, is_wrong = drifting_world(0, 10)
    result = solve_robust(graph, "dcs")
    assert np.sum(~result.loop_accepted & ~is_wrong) > 50  # what the staged option avoids


def test_staged_on_a_clean_graph_is_least_squares() -> None:
    _, graph, _ = drifting_world(2, 0)
    staged, plain = solve_robust(graph, STAGED), solve_robust(graph, "none")
    assert staged.loop_accepted.all()
    np.testing.assert_allclose(staged.poses, plain.poses, atol=1e-6)


def test_pcm_decision_bounds_what_staged_keeps() -> None:
    _, graph, is_wrong = drifting_world(0, 10)
    keep = ~is_wrong
    keep[:5] = False  # a rejection stage that also dropped five correct loops
    result = solve(graph, BackendConfig(), keep)
    np.testing.assert_array_equal(result.loop_accepted, keep)


def test_local_support_of_runs_and_strays() -> None:
    _, graph, is_wrong = drifting_world(0, 40)
    supported = local_support(graph)
    assert supported[~is_wrong].mean() > 0.95 and supported[is_wrong].mean() < 0.2


def test_neighbour_pairs_are_every_close_pair_once() -> None:
    rng = np.random.default_rng(3)
    i = rng.integers(0, 100, 300)
    j = i + rng.integers(2, 100, 300)
    a, b = neighbour_pairs(i, j, 5)
    close = (np.abs(i[:, None] - i[None, :]) <= 5) & (np.abs(j[:, None] - j[None, :]) <= 5)
    expected = {(int(x), int(y)) for x, y in zip(*np.nonzero(np.triu(close, 1)), strict=True)}
    assert len(a) == len(expected) and {(min(p), max(p)) for p in zip(a, b, strict=True)} == expected


def test_incremental_staged_reaches_the_batch_result() -> None:
    truth, graph, is_wrong = drifting_world(0, 40)
    batch = solve_robust(graph, STAGED)
    result, steps = solve_incremental(graph, BackendConfig(incremental=True))
    assert result.robust == STAGED and steps.shape == (len(graph),) and np.all(steps > 0)
    np.testing.assert_array_equal(result.loop_accepted, batch.loop_accepted)
    assert np.abs(result.poses[:, :2, 2] - batch.poses[:, :2, 2]).max() < 1e-3
