"""PCM: pairwise consistency of loops and the maximum clique, on seeded planted outliers."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

from loopgraph.backend import pcm
from loopgraph.backend.pose_graph import Constraint
from tests.backend.test_robust import scenario


def test_planted_loops_are_inconsistent_with_every_loop() -> None:
    s = scenario()
    adjacency = pcm.pairwise_consistency(s.graph)
    assert adjacency.shape == (len(s.is_outlier),) * 2
    np.testing.assert_array_equal(adjacency, adjacency.T)
    assert not adjacency.diagonal().any()
    assert not adjacency[s.is_outlier].any()
    correct = ~s.is_outlier
    assert adjacency[np.ix_(correct, correct)].sum() == correct.sum() * (correct.sum() - 1)


def test_pcm_keeps_exactly_the_correct_loops_2d_and_3d() -> None:
    for dim in (2, 3):
        s = scenario(dim=dim)
        np.testing.assert_array_equal(pcm.pcm_inliers(s.graph), ~s.is_outlier, err_msg=f"{dim}D")


def test_mutually_consistent_wrong_loops_lose_to_the_larger_correct_set() -> None:
    s = scenario()
    # three copies of one wrong loop agree with each other, not with the 20 correct ones
    bad = [c for c in s.graph.loops][-1]
    extra = [Constraint(bad.i + k, bad.j + k, bad.T_i_j, bad.information, "loop") for k in (1, 2, 3)]
    graph = s.graph.with_constraints(list(s.graph.constraints) + extra)
    keep = pcm.pcm_inliers(graph)
    assert keep[: (~s.is_outlier).sum()].all() and not keep[(~s.is_outlier).sum() :].any()


def _random_graph(n: int, p: float, clique: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    A = np.triu(rng.random((n, n)) < p, 1)
    members = rng.choice(n, clique, replace=False)
    A[np.ix_(members, members)] = True
    A = np.triu(A, 1)
    return A | A.T, members


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_exact_and_greedy_cliques_find_a_planted_clique(seed) -> None:
    A, members = _random_graph(150, 0.1, 25, seed)
    exact = pcm.maximum_clique(A)
    greedy = np.zeros(len(A), dtype=bool)
    greedy[pcm._greedy_clique(A, starts=30)] = True
    for keep in (exact, greedy):
        idx = np.flatnonzero(keep)
        assert A[np.ix_(idx, idx)].sum() == len(idx) * (len(idx) - 1)  # a clique
    assert exact.sum() == nx.max_weight_clique(nx.from_numpy_array(A.astype(np.uint8)), weight=None)[1]
    assert set(members) <= set(np.flatnonzero(greedy))


def test_large_graph_uses_the_greedy_clique() -> None:
    A, members = _random_graph(pcm.EXACT_LIMIT + 100, 0.05, 40, 3)
    keep = pcm.maximum_clique(A)
    assert set(np.flatnonzero(keep)) == set(members)


def test_missing_odometry_is_refused() -> None:
    s = scenario()
    graph = s.graph.with_constraints(
        [c for c in s.graph.constraints if not (c.kind == "odometry" and c.i == 10)]
    )
    with pytest.raises(ValueError, match="missing at k"):
        pcm.pcm_inliers(graph)
    with pytest.raises(ValueError, match="probability"):
        pcm.pairwise_consistency(s.graph, 1.5)


def test_reversed_odometry_and_loops_give_the_same_decision() -> None:
    from loopgraph.frontend.geometry import inverse

    s = scenario()
    flipped = []
    for c in s.graph.constraints:
        info = c.information  # diagonal with equal x, y: invariant under the step's adjoint to first order
        if c.kind == "loop" or c.i % 7 == 0:
            flipped.append(Constraint(c.j, c.i, inverse(c.T_i_j), info, c.kind))
        else:
            flipped.append(c)
    graph = s.graph.with_constraints(flipped)
    np.testing.assert_array_equal(pcm.pcm_inliers(graph), ~s.is_outlier)
