"""KITTI (with / without times) and EuRoC readers: exact round trips, file:line errors."""

from __future__ import annotations

import numpy as np
import pytest

from loopgraph.eval import association
from loopgraph.eval.trajectory_io import (
    read_euroc_csv,
    read_kitti,
    read_trajectory,
    read_tum,
    write_kitti,
    write_tum,
)
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.geometry import se3, so3_exp
from loopgraph.frontend.types import Trajectory


def _traj(n=12, seed=0):
    rng = np.random.default_rng(seed)
    poses = se3(so3_exp(rng.normal(size=(n, 3))), rng.normal(scale=50, size=(n, 3)))
    poses[:, :3, :3] *= 1 + rng.normal(scale=1e-7, size=(n, 1, 1))  # KITTI-like, not quite orthonormal
    return Trajectory(np.cumsum(rng.uniform(0.05, 0.2, n)) + 1e9, poses)


def test_kitti_round_trip_is_exact(tmp_path):
    t = _traj()
    write_kitti(tmp_path / "p.txt", t, tmp_path / "times.txt")
    back = read_kitti(tmp_path / "p.txt", tmp_path / "times.txt")
    np.testing.assert_array_equal(back.poses, t.poses)
    np.testing.assert_array_equal(back.stamps, t.stamps)
    write_kitti(tmp_path / "q.txt", back, tmp_path / "times2.txt")
    assert (tmp_path / "q.txt").read_text() == (tmp_path / "p.txt").read_text()
    np.testing.assert_array_equal(read_kitti(tmp_path / "p.txt").stamps, np.arange(len(t)))


def test_kitti_errors_name_file_and_line(tmp_path):
    f = tmp_path / "k.txt"
    f.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0\n")
    with pytest.raises(DataError, match=r"k.txt:2: expected 12 columns"):
        read_kitti(f)
    f.write_text("1 0 0 0 0 1 0 0 0 0 1 x\n")
    with pytest.raises(DataError, match=r"k.txt:1: not a number"):
        read_kitti(f)
    f.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n" * 2)
    (tmp_path / "t.txt").write_text("0.5\n0.5\n")
    with pytest.raises(DataError, match=r"t.txt:2: time stamp"):
        read_kitti(f, tmp_path / "t.txt")
    (tmp_path / "t.txt").write_text("0.5\n")
    with pytest.raises(DataError, match="1 time stamps for 2 poses"):
        read_kitti(f, tmp_path / "t.txt")


def test_euroc_reader(tmp_path):
    f = tmp_path / "data.csv"
    f.write_text(
        "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []\n"
        "1403636579758555392,4.688,-1.786,0.783,0.534,-0.153,-0.827,-0.082,0.1\n"
        "1403636579763555584,4.688,-1.786,0.787,0.534,-0.152,-0.827,-0.082,0.1\n"
    )
    t = read_euroc_csv(f)
    assert t.stamps[0] == pytest.approx(1403636579.758555392)
    q = np.array([-0.153, -0.827, -0.082, 0.534])
    # Written as TUM (x y z w) and read back: the same rotation.
    write_tum(tmp_path / "t.tum", t)
    np.testing.assert_allclose(read_tum(tmp_path / "t.tum").poses, t.poses, atol=1e-15)
    from loopgraph.frontend.geometry import quat_to_rotation

    np.testing.assert_allclose(t.poses[0, :3, :3], quat_to_rotation(q / np.linalg.norm(q)), atol=1e-15)
    f.write_text("1,2,3\n")
    with pytest.raises(DataError, match=r"data.csv:1"):
        read_euroc_csv(f)


def test_duplicate_stamps_option(tmp_path):
    f = tmp_path / "d.tum"
    f.write_text("1 0 0 0 0 0 0 1\n2 1 0 0 0 0 0 1\n2 5 0 0 0 0 0 1\n3 2 0 0 0 0 0 1\n")
    with pytest.raises(DataError, match=r"d.tum:3"):
        read_tum(f)
    t = read_trajectory(f, "tum")
    np.testing.assert_array_equal(t.positions[:, 0], [0, 5, 2])


def test_associate_tolerance_and_offset():
    poses = np.tile(np.eye(4), (5, 1, 1))
    ref = Trajectory(np.arange(5.0), poses)
    est = Trajectory(np.arange(5.0)[:3] + 10.004, poses[:3])
    with pytest.raises(ValueError, match="no matching"):
        association.associate(est, ref)
    a, b = association.associate(est, ref, max_diff=0.01, offset=-10.0)
    np.testing.assert_array_equal(b.stamps, [0, 1, 2])
    assert len(a) == 3
