"""The gtsam wheel's own graph formats read as gtsam reads them."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from loopgraph.backend.g2o import write_g2o
from loopgraph.backend.graph_datasets import (
    pose_graph_format,
    read_city10000,
    read_edge3,
    read_pose_graph,
    read_toro,
)
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.geometry import se2_params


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


@pytest.mark.parametrize(
    ("name", "expected", "reader", "nodes"),
    [
        ("w100.graph", "toro", read_toro, 100),
        ("sphere2500.txt", "edge3", read_edge3, 2500),
        ("T1_city10000_04.txt", "city10000", read_city10000, 10000),
    ],
)
def test_pose_graph_format_is_told_by_the_tags(name, expected, reader, nodes):
    path = gtsam.findExampleDataFile(name)
    assert pose_graph_format(path) == expected
    graph, direct = read_pose_graph(path), reader(path)
    assert len(graph) == nodes
    np.testing.assert_array_equal(graph.poses, direct.poses)
    assert [(c.i, c.j) for c in graph.constraints] == [(c.i, c.j) for c in direct.constraints]


def test_g2o_is_told_from_toro(tmp_path):
    toro = read_toro(gtsam.findExampleDataFile("w100.graph"))
    write_g2o(toro, tmp_path / "w100.g2o")
    assert pose_graph_format(tmp_path / "w100.g2o") == "g2o"
    np.testing.assert_allclose(read_pose_graph(tmp_path / "w100.g2o").poses, toro.poses, atol=1e-12)


def test_unreadable_pose_graph_formats(tmp_path):
    with pytest.raises(DataError, match=r"smallnoise.graph: tags EDGE3 VERTEX3 are none of"):
        pose_graph_format(gtsam.findExampleDataFile("sphere_smallnoise.graph"))
    empty = tmp_path / "empty.g2o"
    empty.write_text("# only a comment\n\n")
    with pytest.raises(DataError, match=r"empty.g2o: no pose-graph lines"):
        read_pose_graph(empty)
    blank = tmp_path / "blank.txt"
    blank.write_text("\n")
    with pytest.raises(DataError, match=r"blank.txt: no EDGE3 lines"):
        read_edge3(blank)
    with pytest.raises(DataError, match=r"blank.txt: no EDGE2 lines"):
        read_city10000(blank)
    with pytest.raises(ValueError, match="unknown pose-graph format 'vertigo'"):
        read_pose_graph(empty, "vertigo")
