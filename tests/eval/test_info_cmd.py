"""``loopgraph info PATH [--json]``: every kind is recognised and counted; bad input is one line."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import scipy.io

from loopgraph.backend.g2o import write_g2o
from loopgraph.backend.pose_graph import Constraint, PoseGraph
from loopgraph.eval.cli import main
from loopgraph.eval.commands.info import format_description
from loopgraph.eval.dataset_info import describe, detect_any_kind
from loopgraph.eval.trajectory_io import write_kitti, write_tum
from loopgraph.frontend.datasets.folder import write_dataset
from loopgraph.frontend.geometry import se2, se3, so3_exp
from loopgraph.frontend.types import Frame, LaserScan, Sequence, Trajectory

REPO = Path(__file__).resolve().parents[2]


def _info(capsys, *argv: str) -> dict:
    assert main(["info", "--json", *argv]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1, "--json prints exactly one line"
    return json.loads(out[0])


def _error(capsys, *argv: str) -> str:
    assert main(["info", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    return err[0]


def _square_graph() -> PoseGraph:
    poses = se2(np.array([0.0, 1.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0, 1.0]), np.zeros(4))
    info = np.diag([100.0, 100.0, 400.0])
    steps = [(0, 1), (1, 2), (2, 3)]
    constraints = [Constraint(i, j, np.linalg.inv(poses[i]) @ poses[j], info, "odometry", "t", 1.0)
                   for i, j in steps]
    constraints.append(Constraint(3, 0, np.linalg.inv(poses[3]) @ poses[0], info, "loop", "t", 1.0))
    return PoseGraph(poses, tuple(constraints))


def test_synthetic(capsys) -> None:
    info = _info(capsys, "synthetic")
    assert info["kind"] == "synthetic" and info["frames"] == 692
    assert info["sensors"] == ["image", "scan", "odometry", "ground_truth"]
    assert info["loop_pairs"] > 0 and info["scans"] == 692 and info["beams"] == 361
    assert info["duration"] == pytest.approx(691 * 0.5)


def test_g2o_graph_with_vertigo_ground_truth(tmp_path, capsys) -> None:
    path = tmp_path / "square.g2o"
    write_g2o(_square_graph(), path)
    (tmp_path / "groundtruth_poses.txt").write_text("0 0 0 0\n1 1 0 0\n2 1 1 0\n3 0 1 0\n")
    (tmp_path / "groundtruth_edges.txt").write_text("0 1 1 0 0 1 0 0 1 0 1\n1 2 1 0 0 1 0 0 1 0 1\n")
    info = _info(capsys, str(path))
    assert (info["kind"], info["dimension"], info["poses"], info["edges"]) == ("g2o", 2, 4, 4)
    assert (info["odometry_edges"], info["loop_edges"]) == (3, 1)
    assert info["path_length"] == pytest.approx(3.0)
    assert (info["ground_truth_poses"], info["ground_truth_edges"]) == (4, 2)
    assert info["ground_truth_path_length"] == pytest.approx(3.0)


def test_g2o_detected_by_content_and_3d(tmp_path) -> None:
    rotations = so3_exp(np.array([[0, 0, 0], [0, 0, 0.1], [0, 0.1, 0.2]]))
    poses = se3(rotations, np.array([[0, 0, 0], [1, 0, 0], [2, 0, 1.0]]))
    step = Constraint(0, 1, np.linalg.inv(poses[0]) @ poses[1], np.eye(6), "odometry", "t", 1.0)
    graph = PoseGraph(poses, (step,))
    path = tmp_path / "graph.txt"
    write_g2o(graph, path)
    assert detect_any_kind(path) == "g2o"
    info = describe(path)
    assert (info["dimension"], info["poses"], info["edges"]) == (3, 3, 1)
    assert info["path_length"] == pytest.approx(1.0 + np.sqrt(2.0))


def test_tum_and_kitti(tmp_path, capsys) -> None:
    stamps = np.array([10.0, 10.5, 11.0, 12.0])
    poses = se3(np.tile(np.eye(3), (4, 1, 1)), np.array([[0, 0, 0], [3, 4, 0], [3, 4, 0], [3, 4, 1.0]]))
    write_tum(tmp_path / "run.tum", Trajectory(stamps, poses))
    write_kitti(tmp_path / "run.txt", Trajectory(stamps, poses))
    tum = _info(capsys, str(tmp_path / "run.tum"))
    assert (tum["kind"], tum["poses"], tum["frames"]) == ("tum", 4, 4)
    assert tum["duration"] == pytest.approx(2.0) and tum["path_length"] == pytest.approx(6.0)
    kitti = _info(capsys, str(tmp_path / "run.txt"))
    assert (kitti["kind"], kitti["poses"]) == ("kitti", 4) and "duration" not in kitti
    assert kitti["path_length"] == pytest.approx(6.0)


def test_tum_repeated_stamp_is_counted(tmp_path, capsys) -> None:
    path = tmp_path / "dup.txt"
    path.write_text("1 0 0 0 0 0 0 1\n2 1 0 0 0 0 0 1\n2 1.1 0 0 0 0 0 1\n3 2 0 0 0 0 0 1\n")
    info = _info(capsys, str(path))
    assert (info["poses"], info["repeated_stamps"]) == (3, 1)


def test_euroc_csv(tmp_path) -> None:
    path = tmp_path / "data.csv"
    path.write_text("#timestamp,p_x,p_y,p_z,q_w,q_x,q_y,q_z\n1000000000,0,0,0,1,0,0,0\n1500000000,1,0,0,1,0,0,0\n")
    info = describe(path)
    assert (info["kind"], info["poses"], info["duration"]) == ("euroc", 2, pytest.approx(0.5))


def _laser_sequence() -> Sequence:
    angles = np.linspace(-np.pi / 2, np.pi / 2, 5)
    frames = [Frame(index=k, stamp=float(k), scan=LaserScan(np.full(5, 2.0), angles, 8.0),
                    odometry=se2(float(k), 0.0, 0.0), ground_truth=se2(2.0 * k, 0.0, 0.0)) for k in range(4)]
    truth = np.zeros((4, 4), dtype=bool)
    truth[3, 0] = truth[3, 1] = True
    return Sequence("laser", tuple(frames), ("scan", "odometry", "ground_truth"), truth, {"kind": "test"})


def test_dataset_folder(tmp_path, capsys) -> None:
    folder = write_dataset(_laser_sequence(), tmp_path / "data")
    info = _info(capsys, str(folder))
    assert (info["kind"], info["frames"], info["scans"], info["beams"]) == ("dataset-folder", 4, 4, 5)
    assert (info["loop_pairs"], info["loop_queries"]) == (2, 1)
    assert info["duration"] == 3.0 and info["path_length"] == pytest.approx(6.0)
    assert info["sensors"] == ["scan", "odometry", "ground_truth"]


def test_image_folder(tmp_path, capsys) -> None:
    for k in range(3):
        cv2.imwrite(str(tmp_path / f"img{k}.png"), np.full((6, 8, 3), 40 * k, dtype=np.uint8))
    info = _info(capsys, str(tmp_path))
    assert (info["kind"], info["frames"], info["image_size"]) == ("image-folder", 3, [8, 6])


def test_carmen_log(tmp_path, capsys) -> None:
    path = tmp_path / "run.log"
    path.write_text(
        "FLASER 3 1 2 3 0 0 0 0 0 0 100.0 h 100.0\n"
        "ODOM 0.5 0 0 0 0 0 100.5 h 100.5\n"
        "FLASER 3 1 2 3 1 0 0 1 0 0 101.0 h 101.0\n"
    )
    info = _info(capsys, str(path))
    assert (info["kind"], info["scans"], info["beams"], info["odometry_records"]) == ("carmen", 2, 3, 1)
    assert info["duration"] == pytest.approx(1.0) and info["path_length"] == pytest.approx(1.0)


def test_loop_matrix(tmp_path, capsys) -> None:
    truth = np.zeros((5, 5))
    truth[3, 0] = truth[4, 0] = truth[4, 1] = 1
    scipy.io.savemat(tmp_path / "gt.mat", {"truth": truth.T})  # upper-triangular on disk
    info = _info(capsys, str(tmp_path / "gt.mat"))
    assert info == {"kind": "loop-matrix", "path": str(tmp_path / "gt.mat"), "frames": 5, "loop_pairs": 3,
                    "loop_queries": 2}


def test_table_output(capsys) -> None:
    assert main(["info", "synthetic"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0].split() == ["kind", "synthetic"]
    assert any(line.startswith("duration") and line.endswith(" s") for line in out.splitlines())


def test_format_description_flattens_nested_values() -> None:
    text = format_description({"kind": "x", "loop_truth": {"a": {"pairs": 3}}, "size": [1, 2], "length": 2.5})
    assert text.splitlines() == ["kind                       x", "loop_truth                 a: pairs 3",
                                 "size                       1, 2", "length                     2.500"]


def test_missing_path_is_one_line(tmp_path, capsys) -> None:
    message = _error(capsys, str(tmp_path / "nothing"))
    assert str(tmp_path / "nothing") in message and "no such file" in message


def test_unknown_kind_is_one_line(tmp_path, capsys) -> None:
    (tmp_path / "notes.txt").write_text("a b c\n")
    assert "not a dataset of a known kind" in _error(capsys, str(tmp_path / "notes.txt"))
    (tmp_path / "empty").mkdir()
    assert "not a dataset of a known kind" in _error(capsys, str(tmp_path / "empty"))


def test_truncated_line_names_file_and_line(tmp_path, capsys) -> None:
    path = tmp_path / "run.txt"
    path.write_text("1 0 0 0 0 0 0 1\n2 1 0 0 0 0 0 1\n3 2 0 0 0 0\n")
    message = _error(capsys, str(path))
    assert f"{path}:3:" in message


def test_bad_g2o_names_file_and_line(tmp_path, capsys) -> None:
    path = tmp_path / "bad.g2o"
    path.write_text("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 nan 0 0\n")
    assert f"{path}:2:" in _error(capsys, str(path))


def test_describe_keeps_the_layering() -> None:
    code = (
        "import sys\n"
        "from loopgraph.frontend.datasets.inspect import describe\n"
        "describe('synthetic')\n"
        "print(','.join(sorted(m for m in sys.modules if m.split('.')[0] in ('backend', 'eval', 'gtsam'))))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


REAL = {
    "lip6_outdoor": {"kind": "lip6-outdoor", "frames": 1063, "loop_pairs": 3704, "loop_queries": 603},
    "carmen/intel-corrected.log.gz": {"kind": "carmen", "frames": 910, "scans": 910, "beams": 180,
                                      "odometry_records": 14541},
    "posegraphs/manhattan/manhattanOlson3500.g2o": {"kind": "g2o", "poses": 3500, "edges": 5598,
                                                    "loop_edges": 2099},
    "posegraphs/ringCity/ringCity.g2o": {"kind": "g2o", "poses": 2361, "loop_edges": 901},
    "posegraphs/intel/intel.g2o": {"kind": "g2o", "poses": 943, "edges": 1837},
    "trajectories/kitti/KITTI_00_gt.txt": {"kind": "kitti", "poses": 4541},
    "trajectories/kitti/KITTI_06_gt.txt": {"kind": "kitti", "poses": 1101},
    "loop_groundtruth/newcollege_groundtruth.mat": {"kind": "loop-matrix", "frames": 2146},
    "loop_groundtruth/citycentre_groundtruth.mat": {"kind": "loop-matrix", "frames": 1237},
}


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_datasets(shared_data: Path, name: str, capsys) -> None:
    info = _info(capsys, str(shared_data / name))
    assert {key: info.get(key) for key in REAL[name]} == REAL[name]
