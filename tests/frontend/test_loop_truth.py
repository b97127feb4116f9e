"""Loop-closure ground truth: .mat matrices, pair lists, truth from poses, and their agreement."""

from __future__ import annotations

import io

import numpy as np
import pytest
import scipy.io
import scipy.sparse
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from loopgraph.frontend.datasets.loop_truth import (
    compare_loop_truth,
    implied_radius,
    loop_truth_from_poses,
    normalise_loop_matrix,
    read_loop_matrix,
    read_loop_pairs,
)
from loopgraph.frontend.errors import DataError


def _kitti_ground_plane(path) -> np.ndarray:
    """(x, z) of KITTI ground-truth poses: entries 3 and 11 of each 3x4 row-major line [m]."""
    return np.loadtxt(path)[:, [3, 11]]


# ---------------------------------------------------------------------------------- real data


def test_lip6_angeli_matrix(shared_data):
    truth = read_loop_matrix(shared_data / "lip6_outdoor" / "groundtruth_angeli2008.mat")
    assert truth.shape == (1063, 1063) and truth.dtype == bool
    assert truth.sum() == 3704
    assert truth.any(axis=1).sum() == 603
    assert not np.triu(truth).any()


def test_lip6_tsintotas_matrix_is_a_superset(shared_data):
    folder = shared_data / "lip6_outdoor"
    angeli = read_loop_matrix(folder / "groundtruth_angeli2008.mat")
    tsintotas = read_loop_matrix(folder / "groundtruth_tsintotas.mat")
    assert tsintotas.sum() == 19571
    assert not (angeli & ~tsintotas).any()
    assert tsintotas.any(axis=1).sum() == 603


@pytest.mark.parametrize(
    ("name", "size", "positives"),
    [("newcollege_groundtruth.mat", 2146, 14832), ("citycentre_groundtruth.mat", 1237, 8321)],
)
def test_other_matrices_load(shared_data, name, size, positives):
    truth = read_loop_matrix(shared_data / "loop_groundtruth" / name)
    assert truth.shape == (size, size)
    assert truth.sum() == positives


def test_kitti06_matrix_matches_poses_at_6m(shared_data):
    truth = read_loop_matrix(shared_data / "loop_groundtruth" / "kitti06_groundtruth.mat")
    positions = _kitti_ground_plane(shared_data / "trajectories" / "kitti" / "KITTI_06_gt.txt")
    assert truth.shape == (len(positions),) * 2 == (1101, 1101)
    radius, f1 = implied_radius(truth, positions, min_gap=50)
    assert radius == 6.0 and f1 == pytest.approx(0.995, abs=0.002)
    report = compare_loop_truth(truth, positions, radius=6.0, min_gap=50)
    assert report["positives_matrix"] == 3287
    assert report["positives_poses"] == 3254
    assert report["both"] == 3254 and report["poses_only"] == 0
    assert report["matrix_only"] == 33
    assert report["matrix_only_distance_max"] == pytest.approx(10.49, abs=0.01)
    assert report["min_gap_matrix"] == 801
    assert report["query_rows_matrix"] == 272


def test_kitti00_matrix_is_loose(shared_data):
    truth = read_loop_matrix(shared_data / "loop_groundtruth" / "kitti00_groundtruth_tsintotas.mat")
    positions = _kitti_ground_plane(shared_data / "trajectories" / "kitti" / "KITTI_00_gt.txt")
    assert truth.shape == (4541, 4541)
    radius, f1 = implied_radius(truth, positions, min_gap=50)
    assert radius == 11.0 and f1 == pytest.approx(0.697, abs=0.002)
    report = compare_loop_truth(truth, positions, radius=10.0, min_gap=50)
    assert report["positives_matrix"] == 34648
    assert report["matrix_only"] == 12172
    assert report["poses_only"] == 7659
    assert report["matrix_distance_max"] == pytest.approx(230.4, abs=0.1)
    assert report["matrix_only_distance_median"] == pytest.approx(14.41, abs=0.01)


# ---------------------------------------------------------------------------------- matrices


def test_normalise_folds_every_orientation():
    lower = np.zeros((4, 4), dtype=np.uint8)
    lower[2, 0] = lower[3, 1] = 1
    expected = lower.astype(bool)
    assert np.array_equal(normalise_loop_matrix(lower), expected)
    assert np.array_equal(normalise_loop_matrix(lower.T), expected)
    assert np.array_equal(normalise_loop_matrix(lower | lower.T), expected)
    with_diagonal = lower + np.eye(4, dtype=np.uint8)
    assert np.array_equal(normalise_loop_matrix(with_diagonal), expected)


def test_normalise_takes_the_union_of_unmirrored_triangles(caplog):
    mixed = np.zeros((4, 4))
    mixed[2, 0] = mixed[1, 3] = 1.0
    with caplog.at_level("WARNING", logger="loopgraph.frontend.datasets.loop_truth"):
        folded = normalise_loop_matrix(mixed)
    assert {tuple(p) for p in np.argwhere(folded)} == {(2, 0), (3, 1)}
    assert "taking their union" in caplog.text


def _expected_lower(pairs: np.ndarray, n: int) -> np.ndarray:
    out = np.zeros((n, n), dtype=bool)
    out[pairs[:, 0], pairs[:, 1]] = True
    return out


@st.composite
def _loop_matrices(draw):
    n = draw(st.integers(2, 12))
    cells = [(i, j) for i in range(n) for j in range(i)]
    chosen = draw(st.lists(st.sampled_from(cells), max_size=len(cells), unique=True))
    pairs = np.array(chosen, dtype=int).reshape(-1, 2)
    orientation = draw(st.sampled_from(["lower", "upper", "symmetric"]))
    kind = draw(st.sampled_from(["uint8", "float64", "bool", "sparse"]))
    return n, pairs, orientation, kind


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(case=_loop_matrices())
def test_savemat_round_trip_is_normalised(tmp_path, case):
    n, pairs, orientation, kind = case
    lower = _expected_lower(pairs, n)
    matrix = {"lower": lower, "upper": lower.T, "symmetric": lower | lower.T}[orientation]
    if kind == "sparse":
        stored = scipy.sparse.csc_matrix(matrix.astype(np.float64))
    else:
        stored = matrix.astype(kind)
    path = tmp_path / f"truth_{orientation}_{kind}.mat"
    scipy.io.savemat(path, {"gt": stored, "note": np.array(["x"]), "vector": np.arange(n)})
    assert np.array_equal(read_loop_matrix(path), lower)


def test_several_candidates_need_a_variable(tmp_path):
    path = tmp_path / "two.mat"
    a = np.tril(np.ones((3, 3)), -1)
    scipy.io.savemat(path, {"first": a, "second": a.T})
    with pytest.raises(DataError, match="several candidate matrices.*first.*second"):
        read_loop_matrix(path)
    assert read_loop_matrix(path, "second").sum() == 3
    with pytest.raises(DataError, match="no 2-D square numeric variable 'third'"):
        read_loop_matrix(path, "third")


def test_no_square_matrix_is_an_error(tmp_path):
    path = tmp_path / "none.mat"
    scipy.io.savemat(path, {"wide": np.zeros((2, 3))})
    with pytest.raises(DataError, match=r"no 2-D square numeric variable; variables: wide \(2, 3\)"):
        read_loop_matrix(path)


def test_nan_entries_are_an_error(tmp_path):
    path = tmp_path / "nan.mat"
    scipy.io.savemat(path, {"gt": np.full((2, 2), np.nan)})
    with pytest.raises(DataError, match="NaN"):
        read_loop_matrix(path)


def test_v73_and_garbage_files_raise_data_error(tmp_path):
    v73 = tmp_path / "v73.mat"
    header = (
        b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 ."
    )
    v73.write_bytes(header.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02IM" + b"\x00" * 512)
    with pytest.raises(DataError, match="v7.3"):
        read_loop_matrix(v73)
    junk = tmp_path / "junk.mat"
    junk.write_bytes(b"not a mat file at all")
    with pytest.raises(DataError, match="junk.mat"):
        read_loop_matrix(junk)
    with pytest.raises(DataError, match="no such file"):
        read_loop_matrix(tmp_path / "missing.mat")


# ---------------------------------------------------------------------------------- pair lists


def test_read_loop_pairs_with_and_without_header(tmp_path):
    with_header = tmp_path / "pairs.csv"
    with_header.write_text("query,match\n5,1\n# comment\n\n2, 4\n")
    truth = read_loop_pairs(with_header, 6)
    assert truth.sum() == 2 and truth[5, 1] and truth[4, 2]
    bare = tmp_path / "bare.csv"
    bare.write_text("3,0\n")
    assert read_loop_pairs(bare, 4)[3, 0]


@pytest.mark.parametrize(
    ("text", "message", "line"),
    [
        ("query,match\n1,9\n", "outside 0..4", 2),
        ("1,0\nx,y\n", "non-integer", 2),
        ("2,2\n", "itself", 1),
        ("1,0,3\n", "expected 2 fields", 1),
    ],
)
def test_read_loop_pairs_errors_name_the_line(tmp_path, text, message, line):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(DataError, match=message) as info:
        read_loop_pairs(path, 5)
    assert info.value.line == line and f"bad.csv:{line}:" in str(info.value)


# ---------------------------------------------------------------------------------- from poses


def test_truth_from_poses_on_a_revisited_line():
    positions = np.array([[0.0, 0], [1, 0], [2, 0], [3, 0], [2.2, 0], [1.1, 0], [0.05, 0.0]])
    truth = loop_truth_from_poses(positions, radius=0.3, min_gap=2)
    assert {tuple(p) for p in np.argwhere(truth)} == {(4, 2), (5, 1), (6, 0)}


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    n=st.integers(1, 60),
    radius=st.floats(0.1, 5.0),
    min_gap=st.integers(1, 10),
    dim=st.sampled_from([2, 3]),
)
def test_truth_from_poses_is_lower_triangular_and_respects_min_gap(seed, n, radius, min_gap, dim):
    positions = np.random.default_rng(seed).uniform(0, 10, (n, dim))
    truth = loop_truth_from_poses(positions, radius, min_gap)
    i, j = np.nonzero(truth)
    assert np.all(i - j >= min_gap)
    assert np.all(np.linalg.norm(positions[i] - positions[j], axis=1) <= radius)
    dist = np.linalg.norm(positions[:, None] - positions[None], axis=2)
    gap = np.arange(n)[:, None] - np.arange(n)[None]
    assert np.array_equal(truth, (dist <= radius) & (gap >= min_gap))


def test_compare_counts_on_a_small_case():
    positions = np.array([[0.0, 0], [5, 0], [10, 0], [0.1, 0], [5.0, 3.0]])
    matrix = np.zeros((5, 5), dtype=bool)
    matrix[3, 0] = True  # 0.1 m: also from poses
    matrix[4, 1] = True  # 3 m: only in the matrix at radius 1
    report = compare_loop_truth(matrix.T, positions, radius=1.0, min_gap=2)
    assert report["positives_matrix"] == 2 and report["positives_poses"] == 1
    assert report["both"] == 1 and report["matrix_only"] == 1 and report["poses_only"] == 0
    assert report["matrix_only_distance_max"] == pytest.approx(3.0)
    assert report["precision"] == 0.5 and report["recall"] == 1.0
    assert implied_radius(matrix, positions, 2, radii=[1.0, 3.0, 20.0])[0] == 3.0


@pytest.mark.parametrize("compressed", [False, True])
def test_truncated_mat_files_raise_data_error(tmp_path, compressed):
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, {"gt": np.tril(np.ones((20, 20)), -1)}, do_compression=compressed)
    data = buffer.getvalue()
    path = tmp_path / "cut.mat"
    for cut in range(0, len(data) - 1, 5):
        path.write_bytes(data[:cut])
        with pytest.raises(DataError, match="cut.mat"):
            read_loop_matrix(path)
