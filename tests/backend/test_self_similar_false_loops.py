"""False loops between the synthetic world's twin places do not pull the map apart.

The twins are exact copies (same geometry and textures), so an appearance method matches them
with full confidence; only the back end can tell. True and planted loops are built from the
world's ground truth, without rendering, so the test is fast and exact.
"""

from __future__ import annotations

import numpy as np
import pytest

from loopgraph.backend.gtsam_adapter import optimize
from loopgraph.backend.pose_graph import build_pose_graph
from loopgraph.eval.metrics import ate
from loopgraph.eval.trajectory_io import trajectory_from_se2
from loopgraph.frontend.datasets.loop_truth import loop_truth_from_poses
from loopgraph.frontend.datasets.synthetic import (
    SyntheticConfig,
    ground_truth_poses,
    odometry_poses,
    self_similar_pairs,
)
from loopgraph.frontend.geometry import relative, se2, se2_params, wrap_angle
from loopgraph.frontend.types import LoopHypothesis

CONFIG = SyntheticConfig()
ODOMETRY_SIGMAS = np.array([0.02, 0.02, 0.01])
INFO = np.diag([0.3**-2, 0.3**-2, 0.05**-2])  # as method fs states its loops


def _loops(pairs, truth_poses, false: bool):
    """Hypotheses as method fs makes them: zero translation, heading from appearance."""
    out = []
    for q, m in pairs:
        dtheta = wrap_angle(se2_params(relative(truth_poses[m], truth_poses[q]))[2])
        out.append(LoopHypothesis(int(q), int(m), 0.99, "planted" if false else "true", {},
                                  se2(0.0, 0.0, float(dtheta)), INFO))
    return out


@pytest.fixture(scope="module")
def world():
    truth = ground_truth_poses(CONFIG)
    odometry = odometry_poses(CONFIG)
    positions = truth[:, :2, 2]
    # True loops: revisits within 0.5 m, every 4th pair (as a front end finds a subset).
    true_pairs = np.argwhere(loop_truth_from_poses(positions, 0.5, CONFIG.loop_min_gap))[::4]
    twins = self_similar_pairs(CONFIG)
    rng = np.random.default_rng(0)
    false_pairs = twins[rng.choice(len(twins), size=40, replace=False)]
    assert np.all(np.linalg.norm(positions[false_pairs[:, 0]] - positions[false_pairs[:, 1]], axis=1) > 5.0)
    return truth, odometry, _loops(true_pairs, truth, False), _loops(false_pairs, truth, True)


def _ate(poses, truth):
    stamps = np.arange(len(truth), dtype=float)
    return ate(trajectory_from_se2(stamps, poses), trajectory_from_se2(stamps, truth), align="se2").rmse


def _solve(world, robust, with_false):
    truth, odometry, true_loops, false_loops = world
    hypotheses = true_loops + (false_loops if with_false else [])
    graph = build_pose_graph(odometry, ODOMETRY_SIGMAS, hypotheses)
    return graph, optimize(graph, robust)


def test_gnc_rejects_every_twin_loop_and_keeps_the_map(world):
    truth, odometry, true_loops, false_loops = world
    _, clean = _solve(world, "none", with_false=False)
    graph, result = _solve(world, "gnc", with_false=True)
    planted = np.array([c.source == "planted" for c in graph.loops])
    assert not result.loop_accepted[planted].any()
    assert result.loop_accepted[~planted].mean() >= 0.95
    clean_ate, robust_ate = _ate(clean.poses, truth), _ate(result.poses, truth)
    odometry_ate = _ate(odometry, truth)
    # Stated bound: within 10 % (plus 2 cm) of the solve that never saw a false loop.
    assert robust_ate <= 1.10 * clean_ate + 0.02
    assert clean_ate < 0.5 * odometry_ate


def test_without_the_robust_option_twin_loops_wreck_the_map(world):
    truth, odometry, _, _ = world
    _, clean = _solve(world, "none", with_false=False)
    _, wrecked = _solve(world, "none", with_false=True)
    # Forty false loops pull the least-squares map metres off: worse than the raw odometry.
    assert _ate(wrecked.poses, truth) > 3.0 * _ate(clean.poses, truth)
    assert _ate(wrecked.poses, truth) > _ate(odometry, truth)
