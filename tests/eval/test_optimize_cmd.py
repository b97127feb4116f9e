"""``loopgraph optimize``: back end only on g2o graphs, 2D and 3D, with a candidates CSV."""

from __future__ import annotations

import csv
import json

import gtsam
import numpy as np
import pytest

from loopgraph.backend.candidates import read_candidates, vertex_ids
from loopgraph.backend.g2o import read_g2o, write_g2o
from loopgraph.eval.cli import main
from loopgraph.frontend.errors import DataError
from tests.backend.test_robust import scenario

OUTPUTS = ("optimized.g2o", "trajectory.tum", "loops.csv", "metrics.json")


def _loops_csv(path):
    with open(path) as handle:
        return list(csv.DictReader(handle))


@pytest.mark.parametrize("dim", [2, 3])
def test_optimize_writes_every_output(tmp_path, dim) -> None:
    s = scenario(dim=dim)
    write_g2o(s.graph, tmp_path / "graph.g2o")
    out = tmp_path / "out"
    assert main(["optimize", str(tmp_path / "graph.g2o"), "--robust", "pcm+gnc", "--out", str(out)]) == 0
    assert all((out / name).is_file() for name in OUTPUTS)
    rows = _loops_csv(out / "loops.csv")
    assert [(int(r["match"]), int(r["query"])) for r in rows] == [(c.i, c.j) for c in s.graph.loops]
    np.testing.assert_array_equal([r["accepted"] == "1" for r in rows], ~s.is_outlier)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["loops_accepted"] == int((~s.is_outlier).sum()) and metrics["seconds"] > 0
    optimized = read_g2o(out / "optimized.g2o")
    assert len(optimized.loops) == metrics["loops_accepted"]  # rejected loops are not written
    assert len((out / "trajectory.tum").read_text().splitlines()) == len(s.graph) + 1


def test_candidates_csv_on_an_odometry_only_graph(tmp_path) -> None:
    s = scenario()
    odometry = s.graph.with_constraints([c for c in s.graph.constraints if c.kind == "odometry"])
    write_g2o(odometry, tmp_path / "odom.g2o")
    lines = ["i,j,dx,dy,dtheta,I11,I12,I13,I22,I23,I33,belief"]
    for c in s.graph.loops:
        x, y, th = c.T_i_j[0, 2], c.T_i_j[1, 2], np.arctan2(c.T_i_j[1, 0], c.T_i_j[0, 0])
        info = c.information[np.triu_indices(3)]
        lines.append(",".join(f"{v:.17g}" for v in (c.i, c.j, x, y, th, *info, 1.0)))
    (tmp_path / "cands.csv").write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    args = ["optimize", str(tmp_path / "odom.g2o"), "--candidates", str(tmp_path / "cands.csv")]
    assert main(args + ["--robust", "gnc", "--out", str(out)]) == 0
    rows = _loops_csv(out / "loops.csv")
    np.testing.assert_array_equal([r["accepted"] == "1" for r in rows], ~s.is_outlier)


def test_incremental_mode(tmp_path) -> None:
    s = scenario(planted=())
    write_g2o(s.graph, tmp_path / "g.g2o")
    out = tmp_path / "out"
    assert (
        main(["optimize", str(tmp_path / "g.g2o"), "--robust", "none", "--incremental", "--out", str(out)])
        == 0
    )
    assert json.loads((out / "metrics.json").read_text())["loops_accepted"] == len(s.graph.loops)


def test_incremental_default_rejects_planted_loops(tmp_path) -> None:
    s = scenario()
    write_g2o(s.graph, tmp_path / "g.g2o")
    out = tmp_path / "out"
    assert main(["optimize", str(tmp_path / "g.g2o"), "--incremental", "--out", str(out)]) == 0
    assert json.loads((out / "metrics.json").read_text())["robust"] == "staged"
    rows = _loops_csv(out / "loops.csv")
    np.testing.assert_array_equal([r["accepted"] == "1" for r in rows], ~s.is_outlier)


def test_vertex_ids_map_candidates(tmp_path) -> None:
    g2o = tmp_path / "ids.g2o"
    g2o.write_text("VERTEX_SE2 10 0 0 0\nVERTEX_SE2 20 1 0 0\nVERTEX_SE2 30 2 0 0\n")
    ids = vertex_ids(g2o)
    np.testing.assert_array_equal(ids, [10, 20, 30])
    (tmp_path / "c.csv").write_text("# a comment\n30,10,-2,0,0,1,0,0,1,0,1\n")
    (c,) = read_candidates(tmp_path / "c.csv", ids, 3)
    assert (c.i, c.j, c.belief) == (2, 0, 1.0)
    (tmp_path / "bad.csv").write_text("30,11,-2,0,0,1,0,0,1,0,1\n")
    with pytest.raises(DataError, match="unknown vertex"):
        read_candidates(tmp_path / "bad.csv", ids, 3)


def test_bad_robust_name_is_a_usage_error(tmp_path, capsys) -> None:
    write_g2o(scenario(planted=()).graph, tmp_path / "g.g2o")
    assert (
        main(["optimize", str(tmp_path / "g.g2o"), "--robust", "ransac", "--out", str(tmp_path / "o")]) == 2
    )
    assert "unknown robust option" in capsys.readouterr().err


def test_optimize_reads_a_toro_graph(tmp_path) -> None:
    from loopgraph.backend.graph_datasets import read_toro

    path = gtsam.findExampleDataFile("w100.graph")
    out = tmp_path / "out"
    assert main(["optimize", path, "--robust", "none", "--out", str(out)]) == 0
    graph = read_toro(path)
    rows = _loops_csv(out / "loops.csv")
    assert [(int(r["match"]), int(r["query"])) for r in rows] == [(c.i, c.j) for c in graph.loops]
    assert len(read_g2o(out / "optimized.g2o")) == len(graph)


def test_edges_only_file_is_optimised_from_its_odometry_chain(tmp_path, capsys) -> None:
    s = scenario()
    write_g2o(s.graph, tmp_path / "g.g2o")
    lines = (tmp_path / "g.g2o").read_text().splitlines()
    (tmp_path / "edges.g2o").write_text("\n".join(x for x in lines if x.startswith("EDGE")) + "\n")
    out = tmp_path / "out"
    assert main(["optimize", str(tmp_path / "edges.g2o"), "--out", str(out)]) == 0
    assert "no vertex lines" in capsys.readouterr().err
    rows = _loops_csv(out / "loops.csv")
    np.testing.assert_array_equal([r["accepted"] == "1" for r in rows], ~s.is_outlier)
