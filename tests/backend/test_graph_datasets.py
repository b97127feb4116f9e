"""The gtsam wheel's own graph formats read as gtsam reads them."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from backend.graph_datasets import read_toro
from frontend.errors import DataError
from frontend.geometry import se2_params


@pytest.mark.parametrize("name", ["w100.graph", "w10000.graph"])
def test_toro_graph_matches_gtsam_load2d(name):
    path = gtsam.findExampleDataFile(name)
    graph = read_toro(path)
    factors, values = gtsam.load2D(path)
    assert len(graph) == values.size()
    assert len(graph.constraints) == factors.size()
    for k in range(0, factors.size(), max(1, factors.size() // 200)):
        factor, ours = factors.at(k), graph.constraints[k]
        assert tuple(factor.keys()) == (ours.i, ours.j)
        m = factor.measured()
        np.testing.assert_allclose(se2_params(ours.T_i_j), [m.x(), m.y(), m.theta()], atol=1e-12)
        R = factor.noiseModel().R()
        np.testing.assert_allclose(ours.information, R.T @ R, rtol=1e-9, atol=1e-9)
    first = values.atPose2(1)
    np.testing.assert_allclose(se2_params(graph.poses[1]), [first.x(), first.y(), first.theta()], atol=1e-12)


def test_toro_bad_lines(tmp_path):
    path = tmp_path / "bad.graph"
    path.write_text("VERTEX2 0 0 0 0\nVERTEX2 1 1 0 0\nEDGE2 1 0 -1 0 0 1 0 1 x 0 0\n")
    with pytest.raises(DataError, match=r"bad.graph:3: not a number"):
        read_toro(path)
    path.write_text("VERTEX2 0 0 0 0\nEDGE2 0 5 1 0 0 1 0 1 1 0 0\n")
    with pytest.raises(DataError, match="not in the file"):
        read_toro(path)
