"""TUM trajectory files: exact round trip, validation with file and line, SE(2) lifting."""

from __future__ import annotations

import numpy as np
import pytest

from loopgraph.eval import trajectory_io
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.geometry import se2, se3, so3_exp
from loopgraph.frontend.types import Trajectory


def _random_trajectory(n: int, seed: int = 0) -> Trajectory:
    rng = np.random.default_rng(seed)
    stamps = 1.3e9 + np.cumsum(rng.uniform(0.01, 0.2, n))
    poses = se3(so3_exp(rng.normal(size=(n, 3))), rng.normal(scale=10.0, size=(n, 3)))
    return Trajectory(stamps, poses)


def test_round_trip_is_exact_for_stamps_and_positions(tmp_path):
    traj = _random_trajectory(50)
    path = tmp_path / "traj.txt"
    trajectory_io.write_tum(path, traj)
    back = trajectory_io.read_tum(path)
    np.testing.assert_array_equal(back.stamps, traj.stamps)
    np.testing.assert_array_equal(back.positions, traj.positions)
    np.testing.assert_allclose(back.poses, traj.poses, atol=1e-14)
    # Read → write → read: the written text is stable.
    trajectory_io.write_tum(tmp_path / "again.txt", back)
    again = trajectory_io.read_tum(tmp_path / "again.txt")
    np.testing.assert_array_equal(again.stamps, back.stamps)
    np.testing.assert_array_equal(again.positions, back.positions)
    np.testing.assert_allclose(again.poses, back.poses, atol=1e-15)


def test_written_file_has_header_and_eight_columns(tmp_path):
    path = tmp_path / "traj.txt"
    trajectory_io.write_tum(path, _random_trajectory(3))
    lines = path.read_text().splitlines()
    assert lines[0] == trajectory_io.TUM_HEADER
    assert [len(line.split()) for line in lines[1:]] == [8, 8, 8]
    assert not list(tmp_path.glob(".*"))  # the atomic writer left no temporary file


def test_read_skips_comments_and_blank_lines_and_normalises_quaternions(tmp_path):
    path = tmp_path / "t.txt"
    path.write_text("# comment\n\n1.0 1 2 3 0 0 0 2\n  \n2.5 4 5 6 0 0 3 3\n# end\n")
    traj = trajectory_io.read_tum(path)
    np.testing.assert_array_equal(traj.stamps, [1.0, 2.5])
    np.testing.assert_array_equal(traj.positions, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_allclose(traj.poses[0, :3, :3], np.eye(3))
    c = np.cos(np.pi / 2)
    np.testing.assert_allclose(traj.poses[1, :3, :3], [[c, -1, 0], [1, c, 0], [0, 0, 1]], atol=1e-15)


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        ("1 0 0 0 0 0 0 1\n2 0 0 0 0 0 1\n", 2, "columns"),
        ("# h\n1 0 0 nan 0 0 0 1\n", 2, "NaN"),
        ("1 0 0 0 0 0 0 1\n2 inf 0 0 0 0 0 1\n", 2, "NaN"),
        ("1 0 0 0 0 0 0 1\n\n1 0 0 0 0 0 0 1\n", 3, "not after"),
        ("2 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", 2, "not after"),
        ("1 0 0 0 0 0 0 0\n", 1, "zero norm"),
        ("1 0 0 0 x 0 0 1\n", 1, "not a number"),
    ],
)
def test_bad_lines_name_file_and_line(tmp_path, text, line, words):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(DataError, match=words) as info:
        trajectory_io.read_tum(path)
    assert info.value.line == line
    assert str(path) in str(info.value)


@pytest.mark.parametrize("text", ["", "# only a comment\n\n"])
def test_empty_file_is_an_error(tmp_path, text):
    path = tmp_path / "empty.txt"
    path.write_text(text)
    with pytest.raises(DataError, match="no poses"):
        trajectory_io.read_tum(path)


def test_missing_file_is_a_data_error(tmp_path):
    with pytest.raises(DataError, match="not found"):
        trajectory_io.read_tum(tmp_path / "nope.txt")


def test_trajectory_from_se2_lifts_onto_the_plane():
    poses = se2([0.0, 1.0, 2.0], [0.0, 0.5, -1.0], [0.0, 0.3, -2.0])
    traj = trajectory_io.trajectory_from_se2(np.array([0.0, 0.1, 0.2]), poses)
    assert traj.poses.shape == (3, 4, 4)
    np.testing.assert_array_equal(traj.positions, [[0, 0, 0], [1, 0.5, 0], [2, -1, 0]])
    np.testing.assert_allclose(np.arctan2(traj.poses[:, 1, 0], traj.poses[:, 0, 0]), [0.0, 0.3, -2.0])
    np.testing.assert_array_equal(traj.poses[:, 2, :3], [[0, 0, 1]] * 3)
    with pytest.raises(ValueError, match=r"\(N, 3, 3\)"):
        trajectory_io.trajectory_from_se2(np.array([0.0]), np.eye(4)[None])
