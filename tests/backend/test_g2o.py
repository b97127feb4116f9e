"""g2o files: exact round trip, errors with file and line, and gtsam's 3D information convention."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from loopgraph.backend.g2o import read_g2o, write_g2o
from loopgraph.backend.pose_graph import Constraint, PoseGraph
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.geometry import relative, se2, se3, so3_exp


def random_information(rng: np.random.Generator, dim: int) -> np.ndarray:
    """Dense symmetric positive definite (dim, dim) matrix, off-diagonal terms included."""
    A = rng.normal(size=(dim, dim))
    return A @ A.T + dim * np.eye(dim) * rng.uniform(1.0, 100.0)


def random_graph(seed: int, dim: int, n: int = 12) -> PoseGraph:
    """Random poses; odometry between neighbours, loops between random pairs, one prior."""
    rng = np.random.default_rng(seed)
    if dim == 2:
        poses = se2(rng.uniform(-20, 20, n), rng.uniform(-20, 20, n), rng.uniform(-np.pi, np.pi, n))
    else:
        poses = se3(so3_exp(rng.normal(0.0, 1.5, (n, 3))), rng.uniform(-20, 20, (n, 3)))
    d = 3 if dim == 2 else 6
    pairs = [(k, k + 1) for k in range(n - 1)] + [p for p in [(0, 7), (9, 2), (3, 11)] if max(p) < n]
    constraints = [
        Constraint(
            i,
            j,
            relative(poses[i], poses[j]),
            random_information(rng, d),
            "odometry" if abs(i - j) == 1 else "loop",
            "g2o",
        )
        for i, j in pairs
    ]
    constraints.append(Constraint(n // 2, n // 2, poses[n // 2], random_information(rng, d), "prior", "gps"))
    return PoseGraph(poses, tuple(constraints))


def assert_same_graph(a: PoseGraph, b: PoseGraph, rotation_atol: float) -> None:
    """Translations, information, ids and kinds exactly; rotations within ``rotation_atol``."""
    assert a.poses.shape == b.poses.shape
    np.testing.assert_array_equal(a.poses[:, :-1, -1], b.poses[:, :-1, -1])
    np.testing.assert_allclose(a.poses[:, :-1, :-1], b.poses[:, :-1, :-1], rtol=0, atol=rotation_atol)
    assert len(a.constraints) == len(b.constraints)
    for ca, cb in zip(a.constraints, b.constraints, strict=True):
        assert (ca.i, ca.j, ca.kind) == (cb.i, cb.j, cb.kind)
        np.testing.assert_array_equal(ca.information, cb.information)
        np.testing.assert_array_equal(ca.T_i_j[:-1, -1], cb.T_i_j[:-1, -1])
        np.testing.assert_allclose(ca.T_i_j[:-1, :-1], cb.T_i_j[:-1, :-1], rtol=0, atol=rotation_atol)


@pytest.mark.parametrize(("dim", "atol"), [(2, 1e-15), (3, 5e-15)])
def test_round_trip_is_exact(tmp_path, dim, atol) -> None:
    graph = random_graph(1, dim)
    path = tmp_path / "graph.g2o"
    write_g2o(graph, path)
    back = read_g2o(path)
    without_prior = graph.with_constraints(c for c in graph.constraints if c.kind != "prior")
    assert_same_graph(back, without_prior, atol)
    assert all(c.source == "g2o" and c.belief == 1.0 for c in back.constraints)
    # and the file is a fixed point after one pass, to within the same rounding
    write_g2o(back, tmp_path / "again.g2o")
    assert_same_graph(read_g2o(tmp_path / "again.g2o"), back, atol)


def test_writes_the_given_poses_and_skips_priors(tmp_path) -> None:
    graph = random_graph(2, 2, n=4)
    solved = graph.poses @ se2(1.0, 0.0, 0.0)
    write_g2o(graph, tmp_path / "g.g2o", poses=solved)
    text = (tmp_path / "g.g2o").read_text().splitlines()
    assert [line.split()[0] for line in text] == ["VERTEX_SE2"] * 4 + ["EDGE_SE2"] * 3
    assert len(text[-1].split()) == 12
    np.testing.assert_allclose(read_g2o(tmp_path / "g.g2o").poses, solved, atol=1e-15)
    with pytest.raises(ValueError, match="shape"):
        write_g2o(graph, tmp_path / "g.g2o", poses=solved[:2])


def _gtsam_graph(graph: PoseGraph) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    factors, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    for k, T in enumerate(graph.poses):
        values.insert(k, gtsam.Pose3(T))
    for c in graph.constraints:
        if c.kind != "prior":
            noise = gtsam.noiseModel.Gaussian.Information(c.information)
            factors.add(gtsam.BetweenFactorPose3(c.i, c.j, gtsam.Pose3(c.T_i_j), noise))
    return factors, values


def _read_with_gtsam(path) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    factors, values = gtsam.readG2o(str(path), True)
    poses = np.stack([values.atPose3(k).matrix() for k in range(values.size())])
    measured = [factors.at(k).measured().matrix() for k in range(factors.size())]
    information = [factors.at(k).noiseModel().information() for k in range(factors.size())]
    return poses, measured, information


def test_3d_information_convention_matches_gtsam(tmp_path) -> None:
    # gtsam.writeG2o prints 6 significant digits, so compare to 1e-5 relative.
    graph = random_graph(3, 3)
    ours, theirs = tmp_path / "ours.g2o", tmp_path / "gtsam.g2o"
    write_g2o(graph, ours)
    gtsam.writeG2o(*_gtsam_graph(graph), str(theirs))
    (p1, m1, i1), (p2, m2, i2) = _read_with_gtsam(ours), _read_with_gtsam(theirs)
    np.testing.assert_allclose(p1, p2, rtol=1e-5, atol=1e-5)
    for a, b, c in zip(m1, m2, [c for c in graph.constraints if c.kind != "prior"], strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(a, c.T_i_j, atol=1e-12)
    for a, b, c in zip(i1, i2, [c for c in graph.constraints if c.kind != "prior"], strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-4)
        # gtsam reads back exactly what we meant: our (rx, ry, rz, x, y, z) information, unscaled
        np.testing.assert_allclose(a, c.information, rtol=1e-12, atol=1e-9)
    # and we read gtsam's file back to the original information (to its 6 digits)
    for c_back, c in zip(read_g2o(theirs).constraints, graph.constraints, strict=False):
        np.testing.assert_allclose(c_back.information, c.information, rtol=1e-5, atol=1e-4)


@pytest.mark.parametrize(
    "name", ["pose3example-offdiagonal.txt", "pose3example-grid.txt", "pose2example.txt"]
)
def test_reads_shipped_datasets_like_gtsam(name) -> None:
    path = gtsam.findExampleDataFile(name)
    is3d = "pose3" in name
    factors, values = gtsam.readG2o(path, is3d)
    graph = read_g2o(path)
    get = values.atPose3 if is3d else values.atPose2
    expected = np.stack([get(k).matrix() for k in range(values.size())])
    np.testing.assert_allclose(graph.poses, expected, atol=1e-12)
    assert len(graph.constraints) == factors.size()
    for k, c in enumerate(graph.constraints):
        f = factors.at(k)
        assert (c.i, c.j) == tuple(f.keys())
        np.testing.assert_allclose(c.T_i_j, f.measured().matrix(), atol=1e-12)
        np.testing.assert_allclose(c.information, f.noiseModel().information(), rtol=1e-9, atol=1e-6)


def test_ids_are_mapped_in_sorted_order_and_kinds_follow(tmp_path) -> None:
    path = tmp_path / "ids.g2o"
    path.write_text(
        "# comment\n"
        "PARAMS_SE2OFFSET 0 0 0 0\n"
        "VERTEX_SE2 10 2 0 0\n"
        "VERTEX_SE2 5 0 0 0\n"
        "VERTEX_SE2 7 1 0 0\n"
        "FIX 5\n"
        "\n"
        "EDGE_SE2 5 7 1 0 0 1 0 0 1 0 1\n"
        "EDGE_SE2 10 7 -1 0 0 1 0 0 1 0 1\n"
        "EDGE_SE2 5 10 2 0 0 1 0 0 1 0 1\n",
        encoding="utf-8",
    )
    graph = read_g2o(path)
    np.testing.assert_array_equal(graph.poses[:, 0, 2], [0.0, 1.0, 2.0])
    assert [(c.i, c.j, c.kind) for c in graph.constraints] == [
        (0, 1, "odometry"),
        (2, 1, "odometry"),
        (0, 2, "loop"),
    ]


VERTEX = "VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 1 0 0\n"
EDGE_INFO = "1 0 0 1 0 1"


@pytest.mark.parametrize(
    ("text", "line", "problem"),
    [
        (VERTEX + "EDGE_SE2 0 1 1 0 0 1 0 0 1 0\n", 3, "needs 11 fields"),
        (VERTEX + f"EDGE_SE2 0 1 1 nan 0 {EDGE_INFO}\n", 3, "NaN"),
        (VERTEX + f"EDGE_SE2 0 1 1 x 0 {EDGE_INFO}\n", 3, "not a number"),
        (VERTEX + f"EDGE_SE2 0 one 1 0 0 {EDGE_INFO}\n", 3, "not an integer"),
        (VERTEX + "VERTEX_XY 2 0 0\n", 3, "unknown tag"),
        (VERTEX + "VERTEX_SE3:QUAT 2 0 0 0 0 0 0 1\n", 3, "mixed"),
        (VERTEX + "VERTEX_SE2 1 5 0 0\n", 3, "defined twice"),
        (VERTEX + f"EDGE_SE2 0 4 1 0 0 {EDGE_INFO}\n", 3, "not defined"),
        (VERTEX + f"EDGE_SE2 1 1 1 0 0 {EDGE_INFO}\n", 3, "itself"),
        ("VERTEX_SE3:QUAT 0 0 0 0 0 0 0 0\n", 1, "zero norm"),
        ("VERTEX_SE2 0 0 inf 0\n", 1, "NaN or infinite"),
    ],
)
def test_malformed_line_names_file_and_line(tmp_path, text, line, problem) -> None:
    path = tmp_path / "bad.g2o"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(DataError, match=problem) as info:
        read_g2o(path)
    assert str(info.value).startswith(f"{path}:{line}: ")
    assert info.value.line == line


def test_unreadable_or_empty_file(tmp_path) -> None:
    with pytest.raises(DataError, match="file not found"):
        read_g2o(tmp_path / "missing.g2o")
    (tmp_path / "empty.g2o").write_text("# nothing\nFIX 0\n", encoding="utf-8")
    with pytest.raises(DataError, match="no VERTEX"):
        read_g2o(tmp_path / "empty.g2o")


def _edges_only(graph: PoseGraph, path) -> None:
    write_g2o(graph, path)
    lines = path.read_text().splitlines()
    path.write_text("\n".join(line for line in lines if not line.startswith("VERTEX")) + "\n")


@pytest.mark.parametrize("dim", [2, 3])
def test_edges_only_file_starts_at_its_odometry_chain(tmp_path, capsys, dim) -> None:
    graph = random_graph(4, dim)
    graph = graph.with_constraints(c for c in graph.constraints if c.kind != "prior")
    _edges_only(graph, tmp_path / "edges.g2o")
    back = read_g2o(tmp_path / "edges.g2o")
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no vertex lines" in err[0] and "edges.g2o" in err[0]
    assert [(c.i, c.j, c.kind) for c in back.constraints] == [(c.i, c.j, c.kind) for c in graph.constraints]
    chain = [np.eye(dim + 1)]
    for c in back.constraints[: len(graph) - 1]:  # the odometry k -> k+1, composed by hand
        chain.append(chain[-1] @ c.T_i_j)
    np.testing.assert_allclose(back.poses, np.stack(chain), atol=1e-9)
    # the graph's own poses obey its odometry exactly, so the relative poses come back
    want = relative(graph.poses[0], graph.poses[5])
    np.testing.assert_allclose(relative(back.poses[0], back.poses[5]), want, atol=1e-9)


def test_edges_only_file_bridges_a_gap_in_the_chain_by_a_loop(tmp_path) -> None:
    graph = random_graph(5, 2)
    kept = [c for c in graph.constraints if c.kind != "prior" and (c.i, c.j) != (6, 7)]
    _edges_only(graph.with_constraints(kept), tmp_path / "gap.g2o")
    back = read_g2o(tmp_path / "gap.g2o")  # node 7 is reached from 0 through the loop (0, 7)
    want = relative(graph.poses[0], graph.poses[7])
    np.testing.assert_allclose(relative(back.poses[0], back.poses[7]), want, atol=1e-9)


def test_edges_only_file_with_an_unreachable_vertex(tmp_path) -> None:
    path = tmp_path / "split.g2o"
    path.write_text(f"EDGE_SE2 0 1 1 0 0 {EDGE_INFO}\nEDGE_SE2 2 3 1 0 0 {EDGE_INFO}\n", encoding="utf-8")
    with pytest.raises(DataError, match="cannot place every node") as info:
        read_g2o(path)
    assert str(info.value).startswith(f"{path}: ")
