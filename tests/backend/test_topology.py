"""Topological map: places from the proximity walk and accepted loops, edges, GraphML round trip."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

from loopgraph.backend.topology import (
    TopologicalMap,
    build_topology,
    planar_poses,
    read_graphml,
    write_graphml,
)
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.geometry import se2, se2_to_se3


def line(xs, y=0.0, theta=0.0) -> np.ndarray:
    xs = np.asarray(xs, dtype=float)
    return se2(xs, np.full_like(xs, y), np.full_like(xs, theta))


def there_and_back() -> np.ndarray:
    """0, 1, ... 9 m along x and back to 0 in 1 m steps: 19 frames."""
    return line(np.r_[np.arange(10.0), np.arange(8.0, -1.0, -1.0)], theta=0.1)


def same_map(a: TopologicalMap, b: TopologicalMap) -> bool:
    def edges(g):
        return sorted((min(u, v), max(u, v), tuple(sorted(d.items()))) for u, v, d in g.edges(data=True))

    return (
        np.array_equal(a.place_of, b.place_of)
        and sorted(a.graph.nodes(data=True)) == sorted(b.graph.nodes(data=True))
        and edges(a.graph) == edges(b.graph)
        and a.graph.graph == b.graph.graph
    )


def test_hand_built_trajectory_counts() -> None:
    # radius 1.5: the walk founds places at x = 0, 2, 4, 6, 8 going out (each holds its anchor and
    # the next frame); on the way back a frame stays in the current place while within 1.5 m of
    # its anchor (x = 7 stays at the place anchored at 8), then revisits the next one.
    topo = build_topology(there_and_back(), [], place_radius=1.5)
    assert topo.graph.number_of_nodes() == 5
    assert topo.place_of.tolist() == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 4, 4, 3, 3, 2, 2, 1, 1, 0]
    assert sorted(topo.graph.edges) == [(0, 1), (1, 2), (2, 3), (3, 4)]
    assert all(d["kind"] == "traversal" and d["count"] == 2 for _, _, d in topo.graph.edges(data=True))
    place = topo.graph.nodes[2]
    assert place["members"] == (4, 5, 14, 15)
    # x = 4, 5, 4, 3: the centroid x = 4 holds frames 4 and 14; the lowest index wins
    assert place["representative"] == 4
    assert (place["x"], place["y"], place["theta"]) == pytest.approx((4.0, 0.0, 0.1))
    assert topo.graph.graph["place_radius"] == 1.5


def test_second_pass_over_the_same_spot_is_one_place() -> None:
    # a square loop of 40 poses driven twice, second lap 0.3 m to the side
    side = np.arange(10.0)
    xy = np.concatenate([np.c_[side, 0 * side], np.c_[10 + 0 * side, side],
                         np.c_[10 - side, 10 + 0 * side], np.c_[0 * side, 10 - side]])
    lap2 = xy + [0.3, 0.3]
    both = np.concatenate([xy, lap2])
    poses = se2(both[:, 0], both[:, 1], np.zeros(len(both)))
    topo = build_topology(poses, [], place_radius=1.5)
    assert np.array_equal(topo.place_of[:40], topo.place_of[40:])
    start = topo.graph.nodes[int(topo.place_of[0])]
    assert {0, 40} <= set(start["members"])


def test_accepted_loop_merges_places_the_walk_split() -> None:
    # x = 0, 1, 2, 3, then back to 1.6: the walk keeps frame 4 in the place anchored at x = 2
    poses = line([0.0, 1.0, 2.0, 3.0, 1.6])
    plain = build_topology(poses, [], 1.5)
    assert plain.place_of.tolist() == [0, 0, 1, 1, 1]
    assert plain.graph.edges[0, 1]["count"] == 1
    # the loop 1-4 (0.6 m apart) says both are one place
    merged = build_topology(poses, [(1, 4)], 1.5)
    assert merged.place_of.tolist() == [0, 0, 0, 0, 0]
    assert merged.graph.number_of_nodes() == 1 and merged.graph.number_of_edges() == 0
    assert merged.graph.nodes[0]["members"] == (0, 1, 2, 3, 4)
    assert merged.graph.nodes[0]["representative"] == 4  # x = 1.6 is nearest the centroid 1.52


def test_far_loop_becomes_a_loop_edge() -> None:
    # two disjoint corridors, no traversal between places 0 and 2; a loop 6 m long links them
    poses = line([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    topo = build_topology(poses, [(0, 6)], place_radius=1.5)
    assert topo.graph.number_of_nodes() == 4
    data = topo.graph.edges[0, 3]
    assert (data["kind"], data["count"], data["traversals"], data["loops"]) == ("loop", 1, 0, 1)
    topo2 = build_topology(poses, [(0, 2)], place_radius=1.5)  # 2 m: between traversed places
    data = topo2.graph.edges[0, 1]
    assert (data["kind"], data["count"], data["traversals"], data["loops"]) == ("traversal", 1, 1, 1)


def test_3d_poses_use_x_y_and_yaw() -> None:
    poses2 = there_and_back()
    poses3 = se2_to_se3(poses2)
    poses3[:, 2, 3] = np.linspace(0.0, 5.0, len(poses3))  # height is ignored
    a, b = build_topology(poses2, [(0, 18)]), build_topology(poses3, [(0, 18)])
    assert np.array_equal(a.place_of, b.place_of) and sorted(a.graph.edges) == sorted(b.graph.edges)
    for n in a.graph.nodes:
        da, db = a.graph.nodes[n], b.graph.nodes[n]
        assert da["members"] == db["members"] and da["representative"] == db["representative"]
        assert (da["x"], da["y"], da["theta"]) == pytest.approx((db["x"], db["y"], db["theta"]), abs=1e-15)
    np.testing.assert_allclose(planar_poses(poses3)[:, 2], 0.1)


def test_graphml_round_trip(tmp_path) -> None:
    topo = build_topology(there_and_back() @ se2(0.1, 0.2, 0.3), [(0, 9), (2, 15)], place_radius=1.2)
    path = tmp_path / "map.graphml"
    write_graphml(topo, path)
    back = read_graphml(path)
    assert same_map(topo, back)
    assert isinstance(back.graph.nodes[0]["members"], tuple)
    assert not list(tmp_path.glob(".*tmp"))  # atomic write leaves no temporary behind


def test_empty_and_bad_input(tmp_path) -> None:
    empty = build_topology(np.zeros((0, 3, 3)), [])
    assert empty.graph.number_of_nodes() == 0 and empty.place_of.shape == (0,)
    write_graphml(empty, tmp_path / "empty.graphml")
    assert same_map(read_graphml(tmp_path / "empty.graphml"), empty)
    with pytest.raises(ValueError, match="outside"):
        build_topology(line([0.0, 1.0]), [(0, 2)])
    with pytest.raises(ValueError, match="place_radius"):
        build_topology(line([0.0]), [], place_radius=0.0)
    with pytest.raises(ValueError, match=r"\(N, 3, 3\)"):
        build_topology(np.zeros((3, 2, 2)), [])
    bad = tmp_path / "bad.graphml"
    bad.write_text("<graphml><graph", encoding="utf-8")
    with pytest.raises(DataError, match="bad.graphml"):
        read_graphml(bad)
    g = nx.Graph()
    g.add_node(0, members="0,2", representative=0, x=0.0, y=0.0, theta=0.0)
    nx.write_graphml(g, tmp_path / "gap.graphml")
    with pytest.raises(DataError, match="partition"):
        read_graphml(tmp_path / "gap.graphml")


def test_deterministic() -> None:
    rng = np.random.default_rng(3)
    xy = np.cumsum(rng.normal(0.0, 0.7, (200, 2)), axis=0)
    poses = se2(xy[:, 0], xy[:, 1], rng.uniform(-np.pi, np.pi, 200))
    loops = [(int(i), int(j)) for i, j in rng.integers(0, 200, (15, 2))]
    a, b = build_topology(poses, loops), build_topology(poses.copy(), list(loops))
    assert same_map(a, b)
    # every frame belongs to exactly one place and places are numbered by first frame
    firsts = [min(m) for _, m in sorted(a.graph.nodes(data="members"))]
    assert firsts == sorted(firsts)
    assert sum(len(m) for _, m in a.graph.nodes(data="members")) == 200
