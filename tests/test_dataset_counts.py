"""Every dataset of ``shared/data/README.md`` loads, with the counts the README gives.

Counts the README does not give were measured on the data and are asserted as measured. Where the
README and the data disagree the data is asserted and the disagreement noted beside it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from loopgraph.backend.g2o import read_g2o
from loopgraph.backend.graph_datasets import read_xytheta
from loopgraph.eval.dataset_info import describe, read_vertigo_edges
from loopgraph.eval.trajectory_io import read_kitti, read_tum
from loopgraph.frontend.datasets.carmen import read_carmen
from loopgraph.frontend.datasets.images import read_lip6_outdoor
from loopgraph.frontend.datasets.loop_truth import read_loop_matrix
from loopgraph.frontend.errors import DataError


def test_lip6_outdoor_angeli(shared_data: Path) -> None:
    sequence = read_lip6_outdoor(shared_data / "lip6_outdoor", truth="angeli")
    assert len(sequence) == 1063
    assert sequence.loop_truth.shape == (1063, 1063)
    assert int(sequence.loop_truth.sum()) == 3704
    assert int(sequence.loop_truth.any(axis=1).sum()) == 603
    assert sequence.frames[0].image.shape == (192, 240, 3)  # 240 x 192 colour
    assert sequence.frames[1062].image.shape == (192, 240, 3)


def test_lip6_outdoor_tsintotas_is_a_superset(shared_data: Path) -> None:
    angeli = read_lip6_outdoor(shared_data / "lip6_outdoor", truth="angeli").loop_truth
    tsintotas = read_lip6_outdoor(shared_data / "lip6_outdoor", truth="tsintotas").loop_truth
    assert int(tsintotas.sum()) == 19571
    assert not np.any(angeli & ~tsintotas)


def test_lip6_outdoor_revisits_start_at_frame_460(shared_data: Path) -> None:
    truth = read_lip6_outdoor(shared_data / "lip6_outdoor").loop_truth
    queries = np.nonzero(truth.any(axis=1))[0]
    assert queries.min() >= 460 and queries.max() <= 1062


def test_lip6_ibow_baseline_has_one_line_per_frame(shared_data: Path) -> None:
    table = np.loadtxt(shared_data / "lip6_outdoor" / "ibow_lcd_loops.txt", ndmin=2)
    assert table.shape == (1063, 7)


# name: (scans, beams, odometry records, path length [m]); ACES and CSAIL odometry measured
CARMEN = {
    "intel": (910, 180, 14541, 500.0),
    "aces": (440, 180, 7814, 323.0),
    "csail": (406, 361, 2394, 380.0),
    "freiburg-079": (4791, 360, 9725, 422.0),
}


@pytest.mark.parametrize("name", sorted(CARMEN))
def test_carmen_counts(shared_data: Path, name: str) -> None:
    scans, beams, odometry, length = CARMEN[name]
    carmen = read_carmen(shared_data / "carmen" / f"{name}-corrected.log.gz")
    assert np.shape(carmen.front.ranges) == (scans, beams)
    assert len(carmen.odom) == odometry
    info = describe(shared_data / "carmen" / f"{name}-corrected.log.gz")
    assert (info["kind"], info["frames"], info["scans"], info["beams"]) == ("carmen", scans, scans, beams)
    assert info["odometry_records"] == odometry
    assert info["path_length"] == pytest.approx(length, rel=0.01)


def test_carmen_freiburg_079_odometry_anchors_and_clock(shared_data: Path) -> None:
    # The README: 9725 ODOM records, 4791 of them anchor copies of the scans' poses; 1061 s.
    info = describe(shared_data / "carmen" / "freiburg-079-corrected.log.gz")
    assert info["odometry_anchor_records"] == 4791
    assert info["stamp_source"] == "timestamp"
    assert info["duration"] == pytest.approx(1061.0, abs=1.0)


def test_carmen_csail_has_no_usable_clock(shared_data: Path) -> None:
    info = describe(shared_data / "carmen" / "csail-corrected.log.gz")
    assert info["stamp_source"] == "index" and "duration" not in info


# file: (poses, edges, loop edges, ground-truth poses, ground-truth edges); ring and the loop
# edges of Intel measured. The ring / ringCity ground-truth edge files list the odometry edges only.
POSEGRAPHS = {
    "manhattan/manhattanOlson3500.g2o": (3500, 5598, 2099, 3500, 5598),
    "ring/ring.g2o": (434, 459, 26, 434, 433),
    "ringCity/ringCity.g2o": (2361, 3261, 901, 2361, 2360),
    "intel/intel.g2o": (943, 1837, 895, None, None),
}


@pytest.mark.parametrize("name", sorted(POSEGRAPHS))
def test_posegraph_counts(shared_data: Path, name: str) -> None:
    poses, edges, loops, truth_poses, truth_edges = POSEGRAPHS[name]
    graph = read_g2o(shared_data / "posegraphs" / name)
    assert graph.poses.shape == (poses, 3, 3)
    assert len(graph.constraints) == edges
    assert sum(c.kind == "loop" for c in graph.constraints) == loops
    info = describe(shared_data / "posegraphs" / name)
    assert (info["poses"], info["edges"], info["loop_edges"], info["dimension"]) == (poses, edges, loops, 2)
    assert info.get("ground_truth_poses") == truth_poses
    assert info.get("ground_truth_edges") == truth_edges


def test_manhattan_ground_truth_files(shared_data: Path) -> None:
    folder = shared_data / "posegraphs" / "manhattan"
    nodes = read_xytheta(folder / "manhattanOlson3500_nodes_groundTruth.dat")
    assert nodes.shape == (3500, 3, 3)
    assert read_vertigo_edges(folder / "manhattanOlson3500_edges_groundTruth.dat") == 5598


@pytest.mark.parametrize("name", ["ring", "ringCity"])
def test_ring_ground_truth_poses(shared_data: Path, name: str) -> None:
    nodes = read_xytheta(shared_data / "posegraphs" / name / "groundtruth_poses.txt")
    assert len(nodes) == POSEGRAPHS[f"{name}/{name}.g2o"][0]


# file: poses (measured; the README gives none)
TUM = {
    "fr2_desk_ORB.txt": 2893,
    "freiburg1_xyz-groundtruth.txt": 3000,
    "freiburg1_xyz-rgbdslam.txt": 788,
    "freiburg1_xyz-rgbdslam_drift.txt": 788,
}


@pytest.mark.parametrize("name", sorted(TUM))
def test_tum_counts(shared_data: Path, name: str) -> None:
    trajectory = read_tum(shared_data / "trajectories" / "tum" / name)
    assert len(trajectory) == TUM[name]
    assert describe(shared_data / "trajectories" / "tum" / name)["poses"] == TUM[name]


def test_tum_fr2_desk_groundtruth_has_a_repeated_stamp(shared_data: Path) -> None:
    # The README lists it as plain TUM ground truth; the data repeats stamp 1311868229.5760 (lines
    # 10862 and 10863, different poses): the strict reader names the line, duplicates="last" keeps
    # the later pose.
    path = shared_data / "trajectories" / "tum" / "fr2_desk_groundtruth.txt"
    table = np.loadtxt(path, comments="#", ndmin=2)
    assert table.shape == (20957, 8)
    assert int(np.sum(np.diff(table[:, 0]) <= 0)) == 1
    with pytest.raises(DataError, match=r"fr2_desk_groundtruth\.txt:10863: "):
        read_tum(path)
    assert len(read_tum(path, duplicates="last")) == 20956
    info = describe(path)
    assert (info["kind"], info["poses"], info["repeated_stamps"]) == ("tum", 20956, 1)


KITTI = {
    "KITTI_00_gt.txt": 4541,
    "KITTI_00_ORB.txt": 4541,
    "KITTI_00_SPTAM.txt": 4541,
    "KITTI_06_gt.txt": 1101,
}


@pytest.mark.parametrize("name", sorted(KITTI))
def test_kitti_file_shapes(shared_data: Path, name: str) -> None:
    table = np.loadtxt(shared_data / "trajectories" / "kitti" / name, ndmin=2)
    assert table.shape == (KITTI[name], 12)
    assert np.all(np.isfinite(table))


@pytest.mark.parametrize("name", sorted(KITTI))
def test_kitti_reader_counts(shared_data: Path, name: str) -> None:
    assert len(read_kitti(shared_data / "trajectories" / "kitti" / name)) == KITTI[name]
    info = describe(shared_data / "trajectories" / "kitti" / name)
    assert (info["kind"], info["poses"]) == ("kitti", KITTI[name])


# file: (size, positives, query rows); positives and query rows measured
LOOP_MATRICES = {
    "kitti06_groundtruth.mat": (1101, 3287, 272),
    "kitti00_groundtruth_tsintotas.mat": (4541, 34648, 851),
    "newcollege_groundtruth.mat": (2146, 14832, 853),
    "citycentre_groundtruth.mat": (1237, 8321, 551),
}


@pytest.mark.parametrize("name", sorted(LOOP_MATRICES))
def test_loop_matrix_counts(shared_data: Path, name: str) -> None:
    size, positives, queries = LOOP_MATRICES[name]
    truth = read_loop_matrix(shared_data / "loop_groundtruth" / name)
    assert truth.shape == (size, size)
    assert (int(truth.sum()), int(truth.any(axis=1).sum())) == (positives, queries)
    assert not np.triu(truth).any()
    info = describe(shared_data / "loop_groundtruth" / name)
    assert (info["kind"], info["frames"], info["loop_pairs"]) == ("loop-matrix", size, positives)


def test_kitti_loop_matrices_match_the_trajectories(shared_data: Path) -> None:
    pairs = (
        ("kitti06_groundtruth.mat", "KITTI_06_gt.txt"),
        ("kitti00_groundtruth_tsintotas.mat", "KITTI_00_gt.txt"),
    )
    for matrix, poses in pairs:
        truth = read_loop_matrix(shared_data / "loop_groundtruth" / matrix)
        table = np.loadtxt(shared_data / "trajectories" / "kitti" / poses, ndmin=2)
        assert len(truth) == len(table)


def test_every_data_folder_is_covered(shared_data: Path) -> None:
    folders = {p.name for p in shared_data.iterdir() if p.is_dir()}
    assert folders == {"lip6_outdoor", "carmen", "posegraphs", "trajectories", "loop_groundtruth"}
    assert {p.name for p in (shared_data / "posegraphs").iterdir()} == {"manhattan", "ring", "ringCity",
                                                                       "intel"}
    tum = {p.name for p in (shared_data / "trajectories" / "tum").iterdir()}
    assert tum == {*TUM, "fr2_desk_groundtruth.txt"}
    assert {p.name for p in (shared_data / "trajectories" / "kitti").iterdir()} == set(KITTI)
    assert {p.name for p in (shared_data / "loop_groundtruth").iterdir()} == set(LOOP_MATRICES)
    logs = {p.name for p in (shared_data / "carmen").glob("*.log.gz")}
    assert logs == {f"{n}-corrected.log.gz" for n in CARMEN}
