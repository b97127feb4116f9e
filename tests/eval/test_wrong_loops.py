"""Wrong-loop (outlier) generator: seeded, the three kinds, the returned mask."""

from __future__ import annotations

import numpy as np
import pytest

from loopgraph.eval.benchmarking.wrong_loops import OUTLIER_KINDS, add_outliers
from tests.backend.test_robust import scenario


@pytest.fixture(scope="module")
def clean():
    return scenario(planted=()).graph


@pytest.mark.parametrize("kind", OUTLIER_KINDS)
def test_seeded_and_counted(clean, kind) -> None:
    g1, mask1 = add_outliers(clean, 25, kind, seed=4)
    g2, mask2 = add_outliers(clean, 25, kind, seed=4)
    g3, _ = add_outliers(clean, 25, kind, seed=5)
    assert len(g1.loops) == len(clean.loops) + 25 and mask1.sum() == 25
    np.testing.assert_array_equal(mask1, mask2)
    assert mask1.shape == (len(g1.loops),) and not mask1[: len(clean.loops)].any()
    planted1 = [(c.i, c.j, c.T_i_j.tobytes()) for c in g1.loops[len(clean.loops) :]]
    planted2 = [(c.i, c.j, c.T_i_j.tobytes()) for c in g2.loops[len(clean.loops) :]]
    planted3 = [(c.i, c.j) for c in g3.loops[len(clean.loops) :]]
    assert planted1 == planted2
    assert [p[:2] for p in planted1] != planted3
    for c in g1.loops[len(clean.loops) :]:
        assert abs(c.i - c.j) >= 2 and c.source == "outlier" and c.belief == 1.0
        np.testing.assert_allclose(c.information, clean.loops[0].information)
    assert g1.constraints[: len(clean.constraints)] == clean.constraints


def test_local_outliers_stay_in_the_window(clean) -> None:
    graph, _ = add_outliers(clean, 200, "local", seed=1, local_window=7)
    gaps = np.array([abs(c.i - c.j) for c in graph.loops[len(clean.loops) :]])
    assert gaps.min() >= 2 and gaps.max() <= 7


def test_grouped_outliers_are_consecutive_and_share_one_measurement(clean) -> None:
    graph, _ = add_outliers(clean, 25, "grouped", seed=2, group_size=10)
    planted = graph.loops[len(clean.loops) :]
    groups = [planted[0:10], planted[10:20], planted[20:25]]  # the last group is cut to the count
    for group in groups:
        i0, j0 = group[0].i, group[0].j
        assert [(c.i - i0, c.j - j0) for c in group] == [(k, k) for k in range(len(group))]
        assert all(np.array_equal(c.T_i_j, group[0].T_i_j) for c in group)


def test_random_outliers_spread_over_the_graph(clean) -> None:
    graph, _ = add_outliers(clean, 500, "random", seed=3)
    ends = np.array([[c.i, c.j] for c in graph.loops[len(clean.loops) :]]).ravel()
    assert ends.min() < 5 and ends.max() > len(clean) - 6
    headings = np.array([np.arctan2(c.T_i_j[1, 0], c.T_i_j[0, 0]) for c in graph.loops[len(clean.loops) :]])
    assert headings.min() < -2.5 and headings.max() > 2.5


def test_3d_outliers_are_proper_rotations() -> None:
    graph = scenario(planted=(), dim=3).graph
    out, _ = add_outliers(graph, 20, "random", seed=0)
    for c in out.loops[len(graph.loops) :]:
        R = c.T_i_j[:3, :3]
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)


def test_zero_outliers_and_bad_arguments(clean) -> None:
    same, mask = add_outliers(clean, 0)
    assert same.constraints == clean.constraints and not mask.any()
    with pytest.raises(ValueError, match="kind"):
        add_outliers(clean, 5, "clustered")
    with pytest.raises(ValueError, match="count"):
        add_outliers(clean, -1)
    with pytest.raises(ValueError, match="too small"):
        add_outliers(clean.__class__(clean.poses[:5], ()), 1)
