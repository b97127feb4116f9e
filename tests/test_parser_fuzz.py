"""Property tests: every parser fed mutated files returns valid data or raises ``DataError``.

Each parser gets a small valid file (written by hand in the format of the real data), mutated by
hypothesis: truncated at a byte, lines deleted, duplicated or swapped, tokens replaced with
``nan``, ``inf``, ``''``, ``x``, huge or negative numbers, and raw bytes spliced in. Any exception
other than ``DataError`` fails the test. Seeded (``derandomize=True``) so every run is the same.
"""

from __future__ import annotations

import csv
import gzip
import io
import json
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import pytest
import scipy.io
import scipy.sparse
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from loopgraph.backend.g2o import read_g2o
from loopgraph.backend.graph_datasets import read_xytheta
from loopgraph.eval.dataset_info import describe, read_vertigo_edges
from loopgraph.eval.trajectory_io import read_euroc_csv, read_kitti, read_tum
from loopgraph.frontend.datasets.carmen import parse_carmen_text, read_carmen
from loopgraph.frontend.datasets.folder import read_dataset, write_dataset
from loopgraph.frontend.datasets.images import decode_image, read_image_csv
from loopgraph.frontend.datasets.loop_truth import read_loop_matrix, read_loop_pairs
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.geometry import se2
from loopgraph.frontend.types import Frame, LaserScan, Sequence

FUZZ = settings(
    derandomize=True,
    max_examples=120,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    database=None,
)

TOKENS = ("nan", "NaN", "inf", "-inf", "", "x", "1e400", "-1e400", "1e308", "-1", "0", "-0",
          "99999999999999999999999", "-99999999999999999999999", "1.5", "\x00", "\xe9", ",", "#")


@st.composite
def mutated(draw, base: bytes) -> bytes:
    """``base`` after 1-3 random edits (line, token and byte level)."""
    data = base
    for _ in range(draw(st.integers(1, 3))):
        lines = data.split(b"\n")
        op = draw(st.sampled_from(("truncate", "delete", "duplicate", "swap", "token", "token", "bytes")))
        if op == "truncate":
            data = data[: draw(st.integers(0, max(len(data) - 1, 0)))]
        elif op in ("delete", "duplicate", "swap") and lines:
            i = draw(st.integers(0, len(lines) - 1))
            j = draw(st.integers(0, len(lines) - 1))
            if op == "delete":
                del lines[i]
            elif op == "duplicate":
                lines.insert(j, lines[i])
            else:
                lines[i], lines[j] = lines[j], lines[i]
            data = b"\n".join(lines)
        elif op == "token" and lines:
            i = draw(st.integers(0, len(lines) - 1))
            sep = b"," if lines[i].count(b",") > lines[i].count(b" ") else b" "
            tokens = lines[i].split(sep)
            k = draw(st.integers(0, len(tokens) - 1))
            tokens[k] = draw(st.sampled_from(TOKENS)).encode("utf-8")
            lines[i] = sep.join(tokens)
            data = b"\n".join(lines)
        else:
            at = draw(st.integers(0, len(data)))
            data = data[:at] + draw(st.binary(min_size=1, max_size=6)) + data[at:]
    return data


def _outcome(parse: Callable[[], object]) -> object | None:
    """The parser's result, or None when it raised ``DataError``; anything else propagates."""
    try:
        return parse()
    except DataError as error:
        assert "\n" not in str(error), "a DataError message must be one line"
        return None


def _on_file(data: bytes, name: str, parse: Callable[[Path], object]) -> object | None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / name
        path.write_bytes(data)
        return _outcome(lambda: parse(path))


# ------------------------------------------------------------------------------------------------
# g2o

G2O_2D = b"""VERTEX_SE2 0 0 0 0
VERTEX_SE2 1 1.03 0.01 -0.02
VERTEX_SE2 2 2.01 0.05 1.56
VERTEX_SE2 3 2.02 1.04 1.57
EDGE_SE2 0 1 1.0 0.0 0.0 500 0 0 500 0 5000
EDGE_SE2 1 2 1.0 0.0 1.5708 500 0 0 500 0 5000
EDGE_SE2 2 3 1.0 0.0 0.0 500 0 0 500 0 5000
EDGE_SE2 3 0 -2.0 1.0 -1.5708 500 0 0 500 0 5000
FIX 0
"""

G2O_3D = b"""VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1
VERTEX_SE3:QUAT 1 1 0 0 0 0 0.0998 0.995
VERTEX_SE3:QUAT 2 2 0.1 0 0 0 0.198 0.980
EDGE_SE3:QUAT 0 1 1 0 0 0 0 0.0998 0.995 100 0 0 0 0 0 100 0 0 0 0 100 0 0 0 400 0 0 400 0 400
EDGE_SE3:QUAT 1 2 1 0.1 0 0 0 0.0998 0.995 100 0 0 0 0 0 100 0 0 0 0 100 0 0 0 400 0 0 400 0 400
EDGE_SE3:QUAT 2 0 -2 0 0 0 0 -0.198 0.980 100 0 0 0 0 0 100 0 0 0 0 100 0 0 0 400 0 0 400 0 400
"""


def _check_graph(graph) -> None:
    if graph is None:
        return
    assert np.all(np.isfinite(graph.poses))
    for c in graph.constraints:
        assert 0 <= c.i < len(graph) and 0 <= c.j < len(graph) and c.i != c.j
        assert np.all(np.isfinite(c.T_i_j)) and np.all(np.isfinite(c.information))


@FUZZ
@given(mutated(G2O_2D))
def test_read_g2o_2d(data: bytes) -> None:
    _check_graph(_on_file(data, "graph.g2o", read_g2o))


@FUZZ
@given(mutated(G2O_3D))
def test_read_g2o_3d(data: bytes) -> None:
    _check_graph(_on_file(data, "graph.g2o", read_g2o))


@settings(FUZZ, max_examples=60)
@given(mutated(G2O_2D))
def test_describe_g2o(data: bytes) -> None:
    info = _on_file(data, "graph.g2o", describe)
    assert info is None or (info["kind"] == "g2o" and info["poses"] >= 1 and info["edges"] >= 0)


# ------------------------------------------------------------------------------------------------
# Trajectories

TUM = b"""# timestamp tx ty tz qx qy qz qw
1305031102.1758 1.3405 0.6266 1.6575 0.6574 0.6126 -0.2949 -0.3248
1305031102.2111 1.3303 0.6256 1.6464 0.6579 0.6161 -0.2932 -0.3189
1305031102.2750 1.3160 0.6254 1.6302 0.6609 0.6199 -0.2893 -0.3086
1305031102.3112 1.3066 0.6256 1.6218 0.6616 0.6220 -0.2869 -0.3047
"""

KITTI = b"""1.0 9.04e-12 2.33e-11 5.55e-17 9.04e-12 1.0 2.39e-10 3.33e-16 2.33e-11 2.39e-10 0.99999 -4.4e-16
0.99999 5.27e-04 -2.07e-03 -4.69e-02 -5.30e-04 0.99999 -1.15e-03 -2.84e-02 2.07e-03 1.16e-03 0.99999 0.859
0.99999 1.05e-03 -4.13e-03 -9.37e-02 -1.06e-03 0.99999 -2.31e-03 -5.68e-02 4.13e-03 2.31e-03 0.99998 1.716
"""

EUROC = b"""#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []
1403636580838555648,4.688319,-1.786938,0.783338,0.534108,-0.153029,-0.827383,-0.082152
1403636580843555328,4.688177,-1.786770,0.787350,0.534640,-0.152990,-0.826976,-0.082863
1403636580848555520,4.688028,-1.786598,0.791382,0.535178,-0.152945,-0.826562,-0.083605
"""


def _check_trajectory(trajectory) -> None:
    if trajectory is not None:
        assert len(trajectory) >= 1 and np.all(np.isfinite(trajectory.poses))
        assert np.all(np.diff(trajectory.stamps) > 0)


@FUZZ
@given(mutated(TUM), st.sampled_from(("error", "last")))
def test_read_tum(data: bytes, duplicates: str) -> None:
    _check_trajectory(_on_file(data, "traj.txt", lambda p: read_tum(p, duplicates=duplicates)))


@FUZZ
@given(mutated(KITTI))
def test_read_kitti(data: bytes) -> None:
    _check_trajectory(_on_file(data, "poses.txt", read_kitti))


@settings(FUZZ, max_examples=60)
@given(mutated(EUROC))
def test_read_euroc_csv(data: bytes) -> None:
    _check_trajectory(_on_file(data, "data.csv", read_euroc_csv))


@settings(FUZZ, max_examples=60)
@given(mutated(TUM))
def test_describe_trajectory(data: bytes) -> None:
    # a mutation may make it look like another kind, or like none: still DataError only
    info = _on_file(data, "traj.txt", describe)
    assert info is None or info["frames"] >= 1


# ------------------------------------------------------------------------------------------------
# CARMEN

CARMEN = b"""# CARMEN Logfile
PARAM robot_front_laser_max 50.0
PARAM laser_front_laser_fov 3.14159
FLASER 5 1.25 2.5 81.83 3.0 0.5 0.0 0.0 0.0 0.0 0.0 0.0 1000.50 host 1000.51
ODOM 0.0 0.0 0.0 0 0 0 1e-42 host 1000.52
ODOM 0.05 0.0 0.01 0 0 0 1000.60 host 1000.61
ODOM 0.10 0.01 0.02 0 0 0 1000.90 host 1000.91
FLASER 5 1.20 2.4 81.83 3.1 0.6 0.10 0.01 0.02 0.10 0.01 0.02 1000.90 host 1000.92
ODOM 0.10 0.01 0.02 0 0 0 1.13 host 1000.93
NEFF 5 0.1
ODOM 0.20 0.02 0.03 0 0 0 1001.30 host 1001.31
FLASER 5 1.10 2.3 81.83 3.2 0.7 0.20 0.02 0.03 0.20 0.02 0.03 1001.30 host 1001.32
RLASER 3 1.0 2.0 3.0 0.20 0.02 0.03 0.20 0.02 0.03 1001.31 host 1001.33
"""


def _check_carmen(carmen) -> None:
    if carmen is None:
        return
    front = carmen.front
    assert len(front) >= 1
    for array in (front.poses, front.odom, front.stamps, carmen.odom):
        assert np.all(np.isfinite(array))
    ranges = front.ranges if isinstance(front.ranges, np.ndarray) else np.concatenate(front.ranges)
    assert np.all(np.isfinite(ranges)) and np.all(ranges >= 0)


@settings(FUZZ, max_examples=200)
@given(mutated(CARMEN))
def test_parse_carmen_text(data: bytes) -> None:
    _check_carmen(_outcome(lambda: parse_carmen_text(data.decode("latin-1"), "fuzz.log")))


@settings(FUZZ, max_examples=60)
@given(mutated(CARMEN), st.booleans())
def test_read_carmen_file(data: bytes, compress: bool) -> None:
    _check_carmen(_on_file(gzip.compress(data) if compress else data, "fuzz.log.gz", read_carmen))


@settings(FUZZ, max_examples=60)
@given(st.integers(0, 400), st.binary(min_size=0, max_size=4))
def test_read_carmen_damaged_gzip(cut: int, junk: bytes) -> None:
    blob = gzip.compress(CARMEN)
    _check_carmen(_on_file(blob[: min(cut, len(blob))] + junk, "fuzz.log.gz", read_carmen))


# ------------------------------------------------------------------------------------------------
# Image folder CSV, loop pairs, images, .mat

IMAGE_CSV = b"""filename,timestamp,odom_x,odom_y,odom_theta,gt_x,gt_y,gt_theta
img0.png,0.0,0.0,0.0,0.0,0.0,0.0,0.0
img1.png,0.5,0.51,0.0,0.01,0.5,0.0,0.0
img2.png,1.0,1.02,0.01,0.02,1.0,0.0,0.0
img10.png,1.5,1.49,0.02,0.02,1.5,0.01,0.0
"""
IMAGE_FILES = [Path(f"img{k}.png") for k in (0, 1, 2, 10)]


@FUZZ
@given(mutated(IMAGE_CSV), st.booleans())
def test_read_image_csv(data: bytes, by_index: bool) -> None:
    if by_index:
        data = data.replace(b"filename", b"index").replace(b"img10.png", b"3").replace(b"img", b"")
        data = data.replace(b".png", b"")
    result = _on_file(data, "frames.csv", lambda p: read_image_csv(p, IMAGE_FILES))
    if result is not None:
        stamps, poses = result
        assert stamps is None or (stamps.shape == (4,) and np.all(np.diff(stamps) > 0))
        for stack in poses.values():
            assert stack.shape == (4, 3, 3) and np.all(np.isfinite(stack))


LOOP_PAIRS = b"""query,match
# comment
5,1
6,2
7,2
3,9
"""


@FUZZ
@given(mutated(LOOP_PAIRS))
def test_read_loop_pairs(data: bytes) -> None:
    truth = _on_file(data, "loops.csv", lambda p: read_loop_pairs(p, 10))
    if truth is not None:
        assert truth.shape == (10, 10) and truth.dtype == bool and not np.triu(truth).any()


def _png(seed: int) -> bytes:
    image = np.random.default_rng(seed).integers(0, 256, (6, 8, 3), dtype=np.uint8)
    return cv2.imencode(".png", image)[1].tobytes()


def _jpeg(seed: int) -> bytes:
    image = np.random.default_rng(seed).integers(0, 256, (6, 8, 3), dtype=np.uint8)
    return cv2.imencode(".jpg", image)[1].tobytes()


@settings(FUZZ, max_examples=80)
@given(st.sampled_from(("png", "jpg")), st.integers(0, 200), st.binary(max_size=8), st.integers(0, 300))
def test_decode_image(ext: str, cut: int, junk: bytes, at: int) -> None:
    blob = _png(1) if ext == "png" else _jpeg(1)
    blob = blob[:at] + junk + blob[at:] if cut % 2 else blob[: max(cut, 0)]
    image = _on_file(blob, f"frame.{ext}", decode_image)
    assert image is None or (image.dtype == np.uint8 and image.ndim in (2, 3))


def _mat_bytes(kind: str = "dense") -> bytes:
    truth = np.zeros((6, 6))
    truth[4, 1] = truth[5, 2] = 1
    value = scipy.sparse.csc_matrix(truth) if kind == "sparse" else truth
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, {"truth": value, "note": "x"}, do_compression=kind == "compressed")
    return buffer.getvalue()


MAT_FILES = {kind: _mat_bytes(kind) for kind in ("dense", "compressed", "sparse")}


def _check_loop_matrix(truth) -> None:
    if truth is not None:
        assert truth.dtype == bool and truth.shape[0] == truth.shape[1] and not np.triu(truth).any()


@settings(FUZZ, max_examples=150)
@given(
    st.sampled_from(sorted(MAT_FILES)), st.integers(0, 700), st.binary(min_size=1, max_size=8), st.booleans()
)
def test_read_loop_matrix(kind: str, at: int, junk: bytes, truncate: bool) -> None:
    blob = MAT_FILES[kind]
    blob = blob[:at] if truncate else blob[:at] + junk + blob[at + len(junk) :]
    _check_loop_matrix(_on_file(blob, "truth.mat", read_loop_matrix))


@pytest.mark.parametrize(
    ("at", "junk"),
    [
        (140, b"\x00" * 5),  # scipy raised UnboundLocalError
        (183, b" \x0e"),  # the real part's tag says miMATRIX: scipy's reader segfaulted
    ],
)
def test_read_loop_matrix_regressions(at: int, junk: bytes) -> None:
    truth = np.zeros((6, 6))
    truth[4, 1] = truth[5, 2] = 1
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, {"truth": truth})
    blob = buffer.getvalue()
    blob = blob[:at] + junk + blob[at + len(junk) :]
    _check_loop_matrix(_on_file(blob, "truth.mat", read_loop_matrix))


def test_read_loop_matrix_never_densifies_a_huge_non_square_matrix(tmp_path: Path) -> None:
    # a corrupt dimension once made this (1.2e9, 6) sparse variable allocate 54 GB (MemoryError)
    huge = scipy.sparse.csc_matrix((np.ones(2), ([4, 5], [1, 2])), shape=(1_205_534_726, 6))
    scipy.io.savemat(tmp_path / "huge.mat", {"truth": huge})
    with pytest.raises(DataError, match="no 2-D square numeric variable"):
        read_loop_matrix(tmp_path / "huge.mat")


# ------------------------------------------------------------------------------------------------
# Dataset folders (frames.csv, scans.csv, loops.csv, dataset.json, images)

def _small_sequence() -> Sequence:
    angles = np.linspace(-np.pi / 2, np.pi / 2, 4)
    frames = []
    for k in range(4):
        image = np.random.default_rng(k).integers(0, 256, (6, 8, 3), dtype=np.uint8)
        scan = LaserScan(np.array([1.0, 2.0, 3.0, 4.0]) + 0.1 * k, angles, 10.0)
        frames.append(Frame(index=k, stamp=0.5 * k, image=image, camera="pinhole", scan=scan,
                            odometry=se2(0.5 * k, 0.01 * k, 0.0), ground_truth=se2(0.5 * k, 0.0, 0.0)))
    truth = np.zeros((4, 4), dtype=bool)
    truth[3, 0] = True
    return Sequence(name="fuzz", frames=tuple(frames), sensors=("image", "scan", "odometry", "ground_truth"),
                    loop_truth=truth, provenance={"kind": "fuzz"})


@pytest.fixture(scope="module")
def dataset_folder(tmp_path_factory) -> Path:
    return write_dataset(_small_sequence(), tmp_path_factory.mktemp("fuzz") / "data")


def _read_mutated_dataset(folder: Path, name: str, data: bytes) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        copy = shutil.copytree(folder, Path(tmp) / "data")
        (copy / name).write_bytes(data)
        sequence = _outcome(lambda: read_dataset(copy, validate=True))
        if sequence is not None:
            assert len(sequence) >= 1
            for frame in sequence.frames:
                assert np.isfinite(frame.stamp)
            if sequence.loop_truth is not None:
                assert not np.triu(sequence.loop_truth).any()
        info = _outcome(lambda: describe(copy))
        assert info is None or info["kind"] == "dataset-folder"


@pytest.mark.parametrize(
    "name", ["frames.csv", "scans.csv", "loops.csv", "dataset.json", "images/000002.png"]
)
def test_read_dataset(dataset_folder: Path, name: str) -> None:
    base = (dataset_folder / name).read_bytes()

    @settings(FUZZ, max_examples=50)
    @given(mutated(base))
    def check(data: bytes) -> None:
        _read_mutated_dataset(dataset_folder, name, data)

    check()


def test_dataset_folder_base_files_are_valid(dataset_folder: Path) -> None:
    assert len(read_dataset(dataset_folder, validate=True)) == 4
    with open(dataset_folder / "frames.csv", newline="") as handle:
        assert len(list(csv.reader(handle))) == 5
    assert json.loads((dataset_folder / "dataset.json").read_text())["frames"] == 4


# ------------------------------------------------------------------------------------------------
# Vertigo ground truth

VERTIGO_NODES = b"0.00000 0.00000 0.00000\n1.00000 0.00000 0.00000\n2.00000 0.00000 1.57080\n"
VERTIGO_POSES = b"0 0.000000 0.000000 0.000000\n1 1.000000 0.000000 0.000000\n2 2.000000 0.000000 0.0\n"
VERTIGO_EDGES = b"""0 1 1.000000 0.000000 0.000000 400.000000 0 0 400.000000 0 131.312254
1 2 1.000000 0.000000 0.000000 400.000000 0 0 400.000000 0 131.312254
"""


@FUZZ
@given(st.sampled_from((VERTIGO_NODES, VERTIGO_POSES)).flatmap(mutated))
def test_read_xytheta(data: bytes) -> None:
    nodes = _on_file(data, "groundtruth_poses.txt", read_xytheta)
    assert nodes is None or (nodes.shape[1:] == (3, 3) and np.all(np.isfinite(nodes)))


@settings(FUZZ, max_examples=60)
@given(mutated(VERTIGO_EDGES))
def test_read_vertigo_edges(data: bytes) -> None:
    count = _on_file(data, "groundtruth_edges.txt", read_vertigo_edges)
    assert count is None or count >= 1


# ------------------------------------------------------------------------------------------------
# The unmutated base files are valid (so the properties above exercise real parses)

@pytest.mark.parametrize(
    ("data", "name", "parse"),
    [
        (G2O_2D, "g.g2o", read_g2o),
        (G2O_3D, "g.g2o", read_g2o),
        (TUM, "t.txt", read_tum),
        (KITTI, "k.txt", read_kitti),
        (EUROC, "e.csv", read_euroc_csv),
        (CARMEN, "c.log", read_carmen),
        (IMAGE_CSV, "f.csv", lambda p: read_image_csv(p, IMAGE_FILES)),
        (LOOP_PAIRS, "l.csv", lambda p: read_loop_pairs(p, 10)),
        (MAT_FILES["dense"], "m.mat", read_loop_matrix),
        (MAT_FILES["compressed"], "m.mat", read_loop_matrix),
        (MAT_FILES["sparse"], "m.mat", read_loop_matrix),
        (VERTIGO_NODES, "n.dat", read_xytheta),
        (VERTIGO_POSES, "p.txt", read_xytheta),
        (VERTIGO_EDGES, "e.txt", read_vertigo_edges),
    ],
)
def test_base_files_parse(data: bytes, name: str, parse: Callable[[Path], object]) -> None:
    assert _on_file(data, name, parse) is not None
