"""The MCL back end (Payá et al.): seeded, corrects a drifting run at its loop closures, gates wrong loops."""

import numpy as np
import pytest

from loopgraph.backend.config import BackendConfig
from loopgraph.backend.mcl import localize, systematic_resample
from loopgraph.backend.pose_graph import build_pose_graph
from loopgraph.backend.solve import solve
from loopgraph.eval.procrustes import shape_difference
from loopgraph.frontend.geometry import relative, se2, se2_params
from loopgraph.frontend.types import LoopHypothesis

LAP = 80  # frames per lap of a 10 m square, 0.5 m apart


def _square_run(laps: int = 2, bias: float = 0.006):
    """Ground truth round a 10 m square twice, and odometry whose heading drifts ``bias`` rad a step."""
    side = np.arange(20) * 0.5
    xy = np.concatenate([np.c_[side, 0 * side], np.c_[10 + 0 * side, side],
                         np.c_[10 - side, 10 + 0 * side], np.c_[0 * side, 10 - side]])  # fmt: skip
    theta = np.repeat([0.0, np.pi / 2, np.pi, -np.pi / 2], 20)
    truth = se2(*np.tile(np.c_[xy, theta], (laps, 1)).T)
    odometry = [truth[0]]
    for k in range(1, len(truth)):
        odometry.append(odometry[-1] @ relative(truth[k - 1], truth[k]) @ se2(0.0, 0.0, bias))
    return truth, np.stack(odometry)


def _loops(count: int, score: float = 0.99) -> list[LoopHypothesis]:
    info = np.diag([0.3**-2, 0.3**-2, 0.05**-2])
    return [
        LoopHypothesis(k, k - LAP, score, "test", {}, se2(0.0, 0.0, 0.0), info)
        for k in range(LAP, LAP + count)
    ]


def _mu(truth, poses):
    return shape_difference(se2_params(truth)[:, :2], se2_params(poses)[:, :2], allow_reflection=False)


def test_mcl_reduces_the_shape_difference_of_a_drifting_run():
    truth, odometry = _square_run()
    graph = build_pose_graph(odometry, np.array([0.02, 0.02, 0.01]), _loops(LAP))
    result = localize(graph, BackendConfig(solver="mcl", particles=300, mcl_seed=1))
    mu_odometry, mu_mcl = _mu(truth, odometry), _mu(truth, result.poses)
    assert mu_mcl < mu_odometry / 5, (mu_odometry, mu_mcl)
    assert result.loop_accepted.all() and result.iterations == LAP
    assert result.robust == "mcl" and result.final_error < result.initial_error


def test_mcl_is_seeded():
    _, odometry = _square_run()
    graph = build_pose_graph(odometry, np.array([0.02, 0.02, 0.01]), _loops(20))
    first = solve(graph, BackendConfig(solver="mcl", particles=100, mcl_seed=4))
    again = solve(graph, BackendConfig(solver="mcl", particles=100, mcl_seed=4))
    other = solve(graph, BackendConfig(solver="mcl", particles=100, mcl_seed=5))
    np.testing.assert_array_equal(first.poses, again.poses)
    assert not np.array_equal(first.poses, other.poses)


def test_a_loop_far_from_every_particle_is_rejected():
    truth, odometry = _square_run(bias=0.0)
    info = np.diag([0.3**-2, 0.3**-2, 0.05**-2])
    wrong = LoopHypothesis(LAP + 10, 45, 0.99, "test", {}, se2(0.0, 0.0, 0.0), info)  # 10 m away
    graph = build_pose_graph(odometry, np.array([0.02, 0.02, 0.01]), [*_loops(5), wrong])
    result = localize(graph, BackendConfig(solver="mcl", particles=200))
    assert result.loop_accepted.tolist() == [True] * 5 + [False]


def test_systematic_resampling_keeps_each_particle_floor_or_ceil_of_its_share():
    rng = np.random.default_rng(0)
    weights = np.array([0.5, 0.25, 0.125, 0.125])
    counts = np.bincount(systematic_resample(weights, rng), minlength=4)
    assert counts.tolist() == [2, 1, 0, 1] or counts.tolist() == [2, 1, 1, 0]


def test_bad_mcl_options_are_errors():
    with pytest.raises(ValueError, match="solver"):
        BackendConfig(solver="ekf")
    with pytest.raises(ValueError, match="particles"):
        BackendConfig(solver="mcl", particles=0)
