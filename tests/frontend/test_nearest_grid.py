"""``frontend.nearest_grid`` answers exactly what ``cKDTree.query(x, distance_upper_bound=gate)`` does."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from loopgraph.frontend.nearest_grid import grid, query_stacked, stack

GATES = (0.05, 0.3, 0.8, 2.0)


def _walls(rng: np.random.Generator, n: int) -> np.ndarray:
    """Scan-like points: ``n`` end points on the walls of a 12 m x 7 m room with a pillar, 1 cm noise."""
    corners = np.array([[-6, -3.5], [6, -3.5], [6, 3.5], [-6, 3.5], [-6, -3.5]], dtype=float)
    side = rng.integers(0, 4, n)
    t = rng.uniform(0, 1, n)[:, None]
    walls = corners[side] + t * (corners[side + 1] - corners[side])
    angle = rng.uniform(0, 2 * np.pi, n // 5)
    pillar = np.stack([1.0 + 0.3 * np.cos(angle), 0.5 + 0.3 * np.sin(angle)], axis=1)
    return np.concatenate([walls[: n - len(pillar)], pillar]) + rng.normal(0, 0.01, (n, 2))


def _moved(points: np.ndarray, rng: np.random.Generator, theta: float, shift: float) -> np.ndarray:
    """``points`` rotated by ``theta`` and shifted by ``shift`` in a random direction (an ICP iterate)."""
    c, s = np.cos(theta), np.sin(theta)
    direction = rng.normal(size=2)
    return points @ np.array([[c, -s], [s, c]]).T + shift * direction / np.linalg.norm(direction)


def _assert_as_tree(points: np.ndarray, queries: np.ndarray, gate: float, strip: float = 0.3) -> None:
    dist, idx = grid(points, strip=strip).query(queries, gate)
    tree_dist, tree_idx = cKDTree(points).query(queries, distance_upper_bound=gate)
    assert dist.tobytes() == tree_dist.tobytes()  # bit for bit, inf where none
    assert np.array_equal(idx, tree_idx)  # len(points) where none


@pytest.mark.parametrize("gate", GATES)
def test_random_points_as_the_tree(gate):
    rng = np.random.default_rng(0)
    points = rng.uniform(-5, 5, (700, 2))
    queries = rng.uniform(-8, 8, (4000, 2))  # many outside the points' extent
    _assert_as_tree(points, queries, gate)


@pytest.mark.parametrize("gate", GATES)
def test_scan_like_points_as_the_tree(gate):
    """Walls seen from an ICP iterate a few degrees and decimetres off, as ICP asks."""
    rng = np.random.default_rng(1)
    target = _walls(rng, 1800)
    for theta, shift in ((0.0, 0.0), (0.05, 0.1), (0.3, 0.8), (1.0, 3.0)):
        _assert_as_tree(target, _moved(_walls(rng, 360), rng, theta, shift), gate)


@pytest.mark.parametrize("strip", [0.02, 0.1, 1.0, 50.0])
def test_any_strip_width_gives_the_same_answers(strip):
    rng = np.random.default_rng(2)
    target = _walls(rng, 500)
    _assert_as_tree(target, _moved(_walls(rng, 300), rng, 0.1, 0.2), 0.5, strip=strip)


def test_a_point_exactly_at_the_gate_does_not_count():
    """scipy keeps a point only when its squared distance is below the gate's square."""
    points = np.array([[0.3, 0.0], [0.0, -5.0]])
    queries = np.zeros((1, 2))
    dist, idx = grid(points).query(queries, 0.3)
    assert dist[0] == np.inf and idx[0] == 2
    dist, idx = grid(points).query(queries, np.nextafter(0.3, 1.0))
    assert dist[0] == 0.3 and idx[0] == 0
    # gates equal to the computed distances themselves, over many directions
    rng = np.random.default_rng(3)
    points = rng.uniform(-1, 1, (300, 2))
    for p in points[:100]:
        gate = float(np.sqrt((0.0 - p[0]) ** 2 + (0.0 - p[1]) ** 2))
        _assert_as_tree(p[None], queries, gate)
        _assert_as_tree(points, queries, gate)


def test_exact_ties_get_the_trees_choice():
    """Duplicated points and mirror pairs tie exactly; the index is the tree's, whichever it is."""
    rng = np.random.default_rng(4)
    base = rng.uniform(-3, 3, (200, 2))
    mirrored = base * np.array([-1.0, 1.0])  # (x, y) and (-x, y) tie for queries on x = 0
    points = np.concatenate([base, base[:100], mirrored])
    queries = np.concatenate([base[:150] + rng.normal(0, 1e-3, (150, 2)), np.c_[np.zeros(200), base[:, 1]]])
    for gate in GATES:
        _assert_as_tree(points, queries, gate)
    # the ties are real: without the tree a plain first-found rule would differ somewhere
    d2 = ((queries[:, None, :] - points[None]) ** 2).sum(axis=2)
    assert ((d2 == d2.min(axis=1, keepdims=True)).sum(axis=1) > 1).sum() > 100


@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_empty_and_tiny_targets(n):
    rng = np.random.default_rng(5)
    points = rng.uniform(-1, 1, (n, 2))
    queries = rng.uniform(-2, 2, (50, 2))
    for gate in GATES:
        dist, idx = grid(points).query(queries, gate)
        if n == 0:
            assert np.all(dist == np.inf) and np.all(idx == 0)
        else:
            _assert_as_tree(points, queries, gate)


def test_stacked_grids_answer_each_row_in_its_own_grid():
    rng = np.random.default_rng(6)
    targets = [_walls(rng, 900), np.zeros((0, 2)), rng.uniform(-5, 5, (40, 2)), _walls(rng, 300) + 2.0]
    grids = [grid(t) for t in targets]
    grid_of = np.array([0, 0, 2, 3, 1, 3, 0])
    queries = np.stack([_moved(_walls(rng, 200), rng, 0.1 * k, 0.2 * k) for k in range(len(grid_of))])
    dist, idx = query_stacked(stack(grids), queries, grid_of, 0.8)
    for k, g in enumerate(grid_of):
        d, i = grids[g].query(queries[k], 0.8)
        assert dist[k].tobytes() == d.tobytes() and np.array_equal(idx[k], i)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="finite"):
        grid(np.array([[0.0, np.nan]]))
    with pytest.raises(ValueError, match="finite"):
        grid(np.zeros((3, 2))).query(np.zeros((1, 2)), np.inf)
    with pytest.raises(ValueError, match="strip widths"):
        stack([grid(np.zeros((3, 2)), strip=0.3), grid(np.zeros((3, 2)), strip=0.2)])
