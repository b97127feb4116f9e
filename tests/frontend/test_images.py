"""Image folders (natural order, lazy decoding, CSV validation) and Lip6 Outdoor."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import scipy.io

from loopgraph.frontend.datasets.images import (
    LazyImageFrames,
    decode_image,
    list_images,
    natural_key,
    read_image_folder,
    read_lip6_outdoor,
)
from loopgraph.frontend.errors import DataError


def _write_images(folder, names, shape=(6, 8)):
    folder.mkdir(exist_ok=True)
    for k, name in enumerate(names):
        grey = name.lower().endswith(".pgm")  # PGM holds grey images only
        image = np.full(shape if grey else (*shape, 3), k * 10 % 256, dtype=np.uint8)
        assert cv2.imwrite(str(folder / name), image)
    return folder


# ---------------------------------------------------------------------------------- ordering


def test_natural_key_orders_digit_runs_numerically():
    names = ["img10.png", "img2.png", "IMG1.png", "000010.jpg", "000009.jpg", "b.png", "a.png"]
    assert sorted(names, key=natural_key) == [
        "000009.jpg",
        "000010.jpg",
        "a.png",
        "b.png",
        "IMG1.png",
        "img2.png",
        "img10.png",
    ]


def test_list_images_filters_extensions_and_sorts(tmp_path):
    folder = _write_images(
        tmp_path / "seq", ["img10.png", "img2.jpg", "img1.BMP", "x.pgm", "y.ppm", "z.jpeg"]
    )
    (folder / "notes.txt").write_text("not an image")
    (folder / "sub.png").mkdir()
    names = [p.name for p in list_images(folder)]
    assert names == ["img1.BMP", "img2.jpg", "img10.png", "x.pgm", "y.ppm", "z.jpeg"]


# ---------------------------------------------------------------------------------- decoding


def test_decode_returns_rgb_and_grey(tmp_path):
    bgr = np.zeros((4, 5, 3), dtype=np.uint8)
    bgr[..., 0] = 255  # blue in OpenCV's BGR order
    cv2.imwrite(str(tmp_path / "blue.png"), bgr)
    rgb = decode_image(tmp_path / "blue.png")
    assert rgb.shape == (4, 5, 3) and rgb[0, 0].tolist() == [0, 0, 255]
    grey = np.arange(20, dtype=np.uint8).reshape(4, 5)
    cv2.imwrite(str(tmp_path / "grey.pgm"), grey)
    assert np.array_equal(decode_image(tmp_path / "grey.pgm"), grey)
    deep = (np.arange(20, dtype=np.uint16).reshape(4, 5) * 3000).astype(np.uint16)
    cv2.imwrite(str(tmp_path / "deep.png"), deep)
    assert np.array_equal(decode_image(tmp_path / "deep.png"), (deep >> 8).astype(np.uint8))


def test_frames_decode_lazily_and_bad_files_name_themselves(tmp_path):
    folder = _write_images(tmp_path / "seq", ["0.png", "1.png", "2.png"])
    (folder / "1.png").write_bytes(b"\x89PNG broken")
    sequence = read_image_folder(folder)  # nothing decoded yet, so no error
    assert len(sequence) == 3 and isinstance(sequence.frames, LazyImageFrames)
    assert sequence.frames[0].image.shape == (6, 8, 3)
    assert sequence.frames[-1].index == 2
    with pytest.raises(DataError, match=r"1\.png: image file does not decode"):
        sequence.frames[1]
    with pytest.raises(IndexError):
        sequence.frames[3]
    assert [f.index for f in sequence.frames[::2]] == [0, 2]


def test_folder_defaults(tmp_path):
    folder = _write_images(tmp_path / "seq", ["a.png", "b.png"])
    sequence = read_image_folder(folder, camera="equirectangular")
    frames = list(sequence.frames)
    assert [f.stamp for f in frames] == [0.0, 1.0]
    assert {f.camera for f in frames} == {"equirectangular"}
    assert sequence.sensors == ("image",) and sequence.loop_truth is None
    assert frames[1].odometry is None and frames[1].ground_truth is None
    with pytest.raises(ValueError, match="camera"):
        read_image_folder(folder, camera="fisheye")
    with pytest.raises(DataError, match="no image files"):
        read_image_folder(_write_images(tmp_path / "empty", []))
    with pytest.raises(DataError, match="no such image folder"):
        read_image_folder(tmp_path / "missing")


# ---------------------------------------------------------------------------------- CSV


def test_csv_with_filenames_in_any_order(tmp_path):
    folder = _write_images(tmp_path / "seq", ["img1.png", "img2.png", "img10.png"])
    table = tmp_path / "poses.csv"
    table.write_text(
        "filename,timestamp,odom_x,odom_y,odom_theta,gt_x,gt_y,gt_theta\n"
        "img10.png,3.0,2,0,0.5,2.1,0,0.4\n"
        "img1.png,1.0,0,0,0,0,0,0\n"
        "img2.png,2.0,1,0,0.25,1.1,0,0.2\n"
    )
    sequence = read_image_folder(folder, csv=table)
    assert sequence.sensors == ("image", "odometry", "ground_truth")
    frames = list(sequence.frames)
    assert [f.stamp for f in frames] == [1.0, 2.0, 3.0]
    assert frames[2].odometry[0, 2] == 2.0
    assert np.arctan2(frames[1].ground_truth[1, 0], frames[1].ground_truth[0, 0]) == pytest.approx(0.2)


def test_csv_with_index_column(tmp_path):
    folder = _write_images(tmp_path / "seq", ["a.png", "b.png"])
    table = tmp_path / "t.csv"
    table.write_text("index,timestamp\n1,5.5\n0,2.0\n")
    assert [f.stamp for f in read_image_folder(folder, csv=table).frames] == [2.0, 5.5]


@pytest.mark.parametrize(
    ("body", "message", "line"),
    [
        ("timestamp\n1\n", "1 data rows for 2 images", None),
        ("timestamp\n1\nx\n", "'x' is not a number", 3),
        ("timestamp\n1\nnan\n", "not finite", 3),
        ("timestamp\n2\n2\n", "strictly increasing", 3),
        ("timestamp,speed\n1\n2\n", "unknown column", 1),
        ("timestamp,odom_x\n1,0\n2,0\n", "missing \\['odom_y', 'odom_theta'\\]", None),
        ("timestamp,gt_x\n1,0\n2\n", "1 fields, header has 2", 3),
        ("index,timestamp\n0,1\n0,2\n", "listed twice", 3),
        ("index,timestamp\n0,1\n7,2\n", "not a frame index", 3),
        ("filename,timestamp\na.png,1\nc.png,2\n", "not an image of the folder", 3),
    ],
)
def test_csv_errors_name_file_and_line(tmp_path, body, message, line):
    folder = _write_images(tmp_path / "seq", ["a.png", "b.png"])
    table = tmp_path / "bad.csv"
    table.write_text(body)
    with pytest.raises(DataError, match=message) as info:
        read_image_folder(folder, csv=table)
    assert info.value.path == table and info.value.line == line
    assert str(info.value).startswith(f"{table}" + (f":{line}" if line else ""))


def test_loop_truth_files_must_match_the_image_count(tmp_path):
    folder = _write_images(tmp_path / "seq", ["a.png", "b.png", "c.png"])
    pairs = tmp_path / "pairs.csv"
    pairs.write_text("2,0\n")
    assert read_image_folder(folder, loop_truth=pairs).loop_truth[2, 0]
    wrong = tmp_path / "wrong.mat"
    scipy.io.savemat(wrong, {"truth": np.zeros((4, 4))})
    with pytest.raises(DataError, match="4x4 but there are 3 images"):
        read_image_folder(folder, loop_truth=wrong)


# ---------------------------------------------------------------------------------- Lip6


def test_lip6_outdoor(shared_data):
    sequence = read_lip6_outdoor(shared_data / "lip6_outdoor")
    assert len(sequence) == 1063
    assert sequence.sensors == ("image",)
    assert sequence.loop_truth.shape == (1063, 1063) and sequence.loop_truth.sum() == 3704
    first, last = sequence.frames[0], sequence.frames[1062]
    assert first.image.shape == (192, 240, 3) and first.camera == "pinhole"
    assert last.index == 1062 and last.stamp == 1062.0
    assert last.odometry is None and last.ground_truth is None
    assert sequence.frames.files[10].name == "000010.jpg"
    assert sequence.provenance["truth"] == "angeli"
    assert read_lip6_outdoor(shared_data / "lip6_outdoor", truth="tsintotas").loop_truth.sum() == 19571
    assert read_lip6_outdoor(shared_data / "lip6_outdoor", truth=None).loop_truth is None


def test_lip6_matrix_size_is_checked(shared_data, tmp_path):
    root = tmp_path / "lip6_outdoor"
    images = sorted((shared_data / "lip6_outdoor" / "images").iterdir())[:5]
    (root / "images").mkdir(parents=True)
    for image in images:
        (root / "images" / image.name).symlink_to(image)
    (root / "groundtruth_angeli2008.mat").symlink_to(
        shared_data / "lip6_outdoor" / "groundtruth_angeli2008.mat"
    )
    with pytest.raises(DataError, match="1063x1063 but there are 5 images"):
        read_lip6_outdoor(root)
    with pytest.raises(ValueError, match="truth"):
        read_lip6_outdoor(root, truth="other")
