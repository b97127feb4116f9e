"""The staged default from a dead-reckoned initial guess: wrong loops out, correct loops kept."""

from __future__ import annotations

import numpy as np
import pytest

from loopgraph.backend.config import BATCH_DEFAULT, STAGED, BackendConfig
from loopgraph.backend.local_support import (
    LocalAgreement,
    local_support,
    neighbour_pairs,
    support_times,
    supported_within,
)
from loopgraph.backend.pose_graph import Constraint, OptimizationResult, PoseGraph
from loopgraph.backend.solve import solve, solve_incremental, solve_robust
from loopgraph.backend.staged import _Backing, _confirmed, _settle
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


def test_local_support_is_support_in_time_order_at_the_end() -> None:
    _, graph, _ = drifting_world(1, 40)
    np.testing.assert_array_equal(local_support(graph), support_times(graph) >= 0)


def test_support_needs_an_agreeing_neighbour_among_the_members() -> None:
    # loops 0-1-2 long, agreeing in a chain; 3 a short loop the odometry confirms, 4 one it refutes
    agreement = LocalAgreement(
        a=np.array([0, 1]),
        b=np.array([1, 2]),
        short=np.array([False, False, False, True, True]),
        odometry_agrees=np.array([False, False, False, True, False]),
        end=np.array([50, 51, 52, 9, 9]),
    )
    every = np.ones(5, dtype=bool)
    np.testing.assert_array_equal(supported_within(agreement, every), [True, True, True, True, False])
    without_1 = every.copy()
    without_1[1] = False
    np.testing.assert_array_equal(supported_within(agreement, without_1), [False, True, False, True, False])
    np.testing.assert_array_equal(supported_within(agreement, ~every), [False, False, False, True, False])


def _result(residuals, accepted) -> OptimizationResult:
    residuals = np.asarray(residuals, dtype=float)
    return OptimizationResult(np.stack([np.eye(3)] * 2), np.ones(len(residuals)), np.asarray(accepted),
                              residuals, 1, 0.0, 0.0, 0.0, "dcs")  # fmt: skip


def test_a_fit_counts_only_with_its_support_fitting_too() -> None:
    # 0 and 1 agree and both fit; 2 fits but its only agreeing neighbour 3 misses; 4 was not
    # supported (not in the DCS solve) and fits; 5 misses
    agreement = LocalAgreement(np.array([0, 2]), np.array([1, 3]), np.zeros(6, bool), np.zeros(6, bool),
                               np.arange(6) + 30)  # fmt: skip
    supported = np.array([True, True, True, True, False, True])
    hypothesis = _result([1.0, 2.0, 0.1, 9.0, 1.0, 5.0], [True, True, True, False, False, False])
    allowed = np.ones(6, dtype=bool)
    graph = PoseGraph(np.stack([np.eye(3)] * 2), ())  # no poses are looked at before the settle
    confirmed = _confirmed(hypothesis, allowed, _Backing(graph, agreement, supported), gate=11.3)
    np.testing.assert_array_equal(confirmed, [True, True, False, False, True, False])
    # without an odometry chain there is no local evidence: every fit counts
    alone = _Backing(graph, None, allowed)
    np.testing.assert_array_equal(_confirmed(hypothesis, allowed, alone, 11.3), [1, 1, 1, 0, 1, 0])


def test_settle_undoes_near_loops_on_trial_that_push_a_fit_out() -> None:
    graph = PoseGraph(np.stack([np.eye(3)] * 2), ())
    calls = []

    def solve(_, robust, keep):  # loop 2 (near) bends the estimate so that loop 0 misses
        calls.append(keep.copy())
        r0 = 5.0 if keep[2] else 1.0
        return _result([r0, 1.0, 4.0, 20.0], keep)

    fitted = np.array([True, True, False, False])
    keep = fitted | np.array([False, False, True, False])
    alone = _Backing(graph, None, np.ones(4, bool))
    result, _ = _settle(graph, graph.poses, keep, np.ones(4, bool), 11.3, alone, solve, fitted=fitted)
    assert [c.tolist() for c in calls] == [keep.tolist(), fitted.tolist()]  # loop 2 stays tried
    np.testing.assert_array_equal(result.loop_accepted, fitted)


def _four_loops(sigma_of_loop_2: float) -> PoseGraph:
    # nodes at the origin; loops 0, 1, 2 fit it exactly, loop 3 is 3 m off
    tight = np.eye(3) / 0.1**2
    loops = [Constraint(0, k + 4, se2(3.0 if k == 3 else 0.0, 0.0, 0.0), tight) for k in range(4)]
    loops[2] = Constraint(0, 6, np.eye(3), np.diag([1.0, 1.0, 100.0]) / sigma_of_loop_2**2)
    return PoseGraph(np.stack([np.eye(3)] * 8), tuple(loops))


@pytest.mark.parametrize("sigma, kept", [(1.3, False), (0.3, True)])
def test_settle_keeps_a_supported_loop_beside_a_kept_neighbour_or_when_its_fit_refutes_its_support(
    sigma: float, kept: bool
) -> None:
    # loops 0-1 agree, 2-3 agree; all four were supported. The first solve keeps 0, 1 and 2
    # (2 was confirmed with 3, which then misses by 3 m); 2 still fits. Loose (1.3 m), it would
    # fit had 3 been right too (r^2 5.3 < 11.3): its fit is no evidence, and it is dropped.
    # Tight (0.3 m), it would have missed (r^2 100): its fit refutes 3, and it stays
    graph = _four_loops(sigma)
    agreement = LocalAgreement(np.array([0, 2]), np.array([1, 3]), np.zeros(4, bool), np.zeros(4, bool),
                               np.arange(4) + 30)  # fmt: skip
    backing = _Backing(graph, agreement, np.ones(4, bool))

    def solve(g, robust, keep):
        return OptimizationResult(g.poses, np.ones(4), keep.copy(), np.array([1.0, 1.0, 1.5, 60.0]), 1, 0.0,
                                  0.0, 0.0, "none")  # fmt: skip

    keep = np.array([True, True, True, False])
    result, _ = _settle(graph, graph.poses, keep, np.ones(4, bool), 11.3, backing, solve)
    np.testing.assert_array_equal(result.loop_accepted, [True, True, kept, False])
    # judged alone (no odometry chain), the same fits all stand
    alone = _Backing(graph, None, np.ones(4, bool))
    result, _ = _settle(graph, graph.poses, keep, np.ones(4, bool), 11.3, alone, solve)
    np.testing.assert_array_equal(result.loop_accepted, keep)


def test_a_wrong_loop_that_bends_an_unconstrained_stretch_is_refused(shared_data) -> None:
    # ringCity + 1000 grouped wrong loops, seed 2: one loop of a group fitted at r^2 0.01 while its
    # nine agreeing neighbours missed; with it least squares ended at 1.39x the clean ATE
    from loopgraph.backend.graph_datasets import load_vertigo
    from loopgraph.eval.benchmarking.robust_cells import precision_recall
    from loopgraph.eval.benchmarking.wrong_loops import add_outliers
    from loopgraph.eval.metrics import ate_rmse

    bench = load_vertigo("ringCity", shared_data / "posegraphs")
    graph, is_wrong = add_outliers(bench.graph, 1000, "grouped", 2)
    clean = ate_rmse(solve_robust(bench.graph, "none").poses, bench.truth)
    result = solve_robust(graph, STAGED)
    precision, recall = precision_recall(result.loop_accepted, is_wrong)
    assert precision == 1.0 and recall == 1.0
    assert ate_rmse(result.poses, bench.truth) == pytest.approx(clean, rel=1e-3)


def test_loops_in_one_place_far_from_the_dead_reckoned_guess_are_kept() -> None:
    # Four laps whose odometry turns 0.01 rad too much per metre (the heading bias of wheel
    # odometry), so dead reckoning ends metres off; loops only where the last lap ends, back to
    # where the first began (one revisit, as laser-bayes's tracking gives on CSAIL). DCS at the
    # gate, started from dead reckoning, switches each of them off; least squares fits them all.
    from scipy.stats import chi2

    from loopgraph.backend.gtsam_adapter import optimize

    rng = np.random.default_rng(3)
    truth = square_truth(N)
    bias = se2(0.0, 0.0, 0.01)
    steps = [
        relative(truth[k], truth[k + 1]) @ bias @ se2_exp(rng.normal(0, ODOM_SIGMA / 10))
        for k in range(N - 1)
    ]
    odometry = [truth[0]]
    for step in steps:
        odometry.append(odometry[-1] @ step)
    pairs = [(i, N - LAP + i) for i in range(0, 12)]
    measured = [relative(truth[i], truth[j]) @ se2_exp(rng.normal(0, LOOP_SIGMA)) for i, j in pairs]
    odometry_information, loop_information = np.diag(ODOM_SIGMA**-2.0), np.diag(LOOP_SIGMA**-2.0)
    constraints = [Constraint(k, k + 1, steps[k], odometry_information, "odometry") for k in range(N - 1)]
    loops = zip(pairs, measured, strict=True)
    constraints += [Constraint(i, j, Z, loop_information, "loop") for (i, j), Z in loops]
    graph = PoseGraph(np.stack(odometry), tuple(constraints))
    assert ate(graph.poses, truth) > 3.0
    dcs = optimize(graph, "dcs", dcs_phi=float(chi2.ppf(0.99, 3)))
    assert not dcs.loop_accepted.any()  # the case: every loop off from the dead-reckoned guess
    result = solve_robust(graph, STAGED)
    plain = solve_robust(graph, "none")
    assert result.loop_accepted.all()
    np.testing.assert_allclose(result.poses, plain.poses, atol=1e-6)
