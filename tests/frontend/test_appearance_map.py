"""Payá et al.'s incremental topological map: the four insertion steps, eq. 2, and the loop decision."""

import numpy as np
import pytest

from loopgraph.frontend.appearance_map import AppearanceMap
from loopgraph.frontend.methods.appearance_map import AppearanceMapConfig, AppearanceMapMethod
from loopgraph.frontend.types import Frame


def _insert_all(points: np.ndarray, threshold: float) -> tuple[AppearanceMap, list]:
    """Insert 1-D 'descriptors' (positions on a line; distance = |a - b|)."""
    amap = AppearanceMap(threshold)
    return amap, [amap.insert(np.abs(points[:k] - p)) for k, p in enumerate(points)]


def test_the_four_insertion_steps():
    # Th_min = 1 / 0.5: an image joins a node whose representative is closer than 0.5.
    # 0 founds node 0 and 0.2 joins it (step 1); 1, 2, 3 found nodes 1-3, a chain 0-1-2-3 (step 4);
    # 0.1 is like neither node 3 nor its neighbour 2 but like node 0: a loop (step 3, linking 3-0);
    # 1.1 is not like node 0 but like its neighbour 1 (step 2); 5 founds node 4 next to node 1;
    # 2.9 is like node 3, which is not linked to node 4 (step 3).
    points = np.array([0.0, 0.2, 1.0, 2.0, 3.0, 0.1, 1.1, 5.0, 2.9])
    amap, steps = _insert_all(points, 1 / 0.5)
    assert [s.step for s in steps] == [4, 1, 4, 4, 4, 3, 2, 4, 3]
    assert [s.node for s in steps] == [0, 0, 1, 2, 3, 0, 1, 4, 3]
    assert steps[5].similarity == pytest.approx(1 / 0.1)
    assert amap.edges == {(0, 1): 2, (1, 2): 1, (2, 3): 1, (0, 3): 1, (1, 4): 1, (3, 4): 1}
    assert amap.loops == [1, 0, 0, 1, 0]
    assert amap.earlier_visit_members(0) == [0, 1]  # the revisit began at slot 5


def test_representative_is_eq_2():
    amap = AppearanceMap(1 / 10.0)  # everything joins one node
    for k, p in enumerate([0.0, 1.0, 3.0, 4.0]):
        amap.insert(np.abs(np.array([0.0, 1.0, 3.0, 4.0])[:k] - p))
    # max distance to another member: 0 -> 4, 1 -> 3, 3 -> 3, 4 -> 4: the earliest of the minima
    assert amap.nodes[0].representative == 1
    snapshot = amap.snapshot(np.array([10, 11, 12, 13]))
    assert snapshot.members == ((10, 11, 12, 13),) and snapshot.representatives == (11,)


def _frame(index: int, image: np.ndarray) -> Frame:
    return Frame(index=index, stamp=float(index), image=image, camera="equirectangular")


def _places(count: int) -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    return [rng.integers(0, 256, size=(32, 128), dtype=np.uint8) for _ in range(count)]


@pytest.mark.parametrize(("rule", "loops"), [("paper", [60]), ("revisit", [60, 61, 62, 63])])
def test_a_loop_is_a_join_of_a_node_from_an_earlier_visit(rule, loops):
    # places 0..59, then a revisit of places 10..13: noise images, identical on a revisit
    images = _places(60)
    sequence = [*range(60), 10, 11, 12, 13]
    method = AppearanceMapMethod(
        AppearanceMapConfig(min_similarity=1 / 0.05, loops=rule, exclusion_window=20)
    )
    detections = [method.observe(_frame(k, images[p])) for k, p in enumerate(sequence)]
    accepted = [(d.query, d.accepted[0].match) for d in detections if d.accepted]
    assert accepted == [(q, sequence[q]) for q in loops]
    assert detections[60].accepted[0].evidence["step"] == 3.0  # the first revisit frame: step 3
    if rule == "revisit":
        assert detections[61].accepted[0].evidence["step"] == 2.0  # then along the neighbour links
    snapshot = method.appearance_map()
    assert len(snapshot.members) == 60 and snapshot.loops[10] == 1
    assert abs(detections[60].accepted[0].evidence["dtheta"]) < 1e-9  # identical views
