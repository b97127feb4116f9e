"""iSAM2 node by node against the batch solve of the same graph."""

from __future__ import annotations

import numpy as np
import pytest

from loopgraph.backend.gtsam_adapter import INCREMENTAL_KERNELS, optimize, optimize_incremental
from tests.backend.test_robust import scenario

# Stated tolerance: after the final updates iSAM2's positions are within 1 mm of batch LM and
# its graph error within 0.1 % (measured: 2.3e-4 m and 6e-8 relative on these graphs).
POSITION_TOL = 1e-3
ERROR_RTOL = 1e-3


def _positions(poses: np.ndarray) -> np.ndarray:
    d = poses.shape[1] - 1
    return poses[:, :d, d]


@pytest.mark.parametrize("dim", [2, 3])
def test_incremental_matches_batch(dim) -> None:
    graph = scenario(planted=(), dim=dim, bias=0.005).graph
    batch = optimize(graph, "none")
    result, steps = optimize_incremental(graph)
    assert steps.shape == (len(graph),) and np.all(steps > 0)
    assert np.abs(_positions(result.poses) - _positions(batch.poses)).max() < POSITION_TOL
    assert result.final_error == pytest.approx(batch.final_error, rel=ERROR_RTOL)
    assert result.loop_accepted.all() and result.seconds >= steps.sum()


def test_incremental_kernel_matches_batch_kernel() -> None:
    graph = scenario(planted=()).graph
    batch = optimize(graph, "cauchy")
    result, _ = optimize_incremental(graph, "cauchy")
    assert np.abs(_positions(result.poses) - _positions(batch.poses)).max() < POSITION_TOL
    np.testing.assert_allclose(result.loop_weights, batch.loop_weights, atol=5e-3)


def test_incremental_refuses_batch_only_options() -> None:
    graph = scenario(planted=()).graph
    assert "switchable" not in INCREMENTAL_KERNELS and "gnc" not in INCREMENTAL_KERNELS
    with pytest.raises(ValueError, match="incremental robust option"):
        optimize_incremental(graph, "gnc")
