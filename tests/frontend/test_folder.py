"""Dataset folders: exact write/read round trip, atomic output, one-line errors for bad input."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from loopgraph.frontend.datasets import synthetic as syn
from loopgraph.frontend.datasets.folder import FRAMES_HEADER, read_dataset, write_dataset
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.geometry import se2, se2_params
from loopgraph.frontend.types import Frame, LaserScan, Sequence

CONFIG = syn.SyntheticConfig(frames=20, occluders=3, illumination_change=0.3)


@pytest.fixture(scope="module")
def original():
    return syn.generate(CONFIG)


@pytest.fixture(scope="module")
def written(original, tmp_path_factory):
    return write_dataset(original, tmp_path_factory.mktemp("written") / "data")


@pytest.fixture
def dataset(written, tmp_path):
    """A private copy of the written dataset, free to damage."""
    return shutil.copytree(written, tmp_path / "data")


def _rewrite_line(path, line: int, edit) -> None:
    lines = path.read_text().splitlines()
    lines[line - 1] = edit(lines[line - 1])
    path.write_text("\n".join(lines) + "\n")


def _rebuilt(pose):
    return se2(*se2_params(pose))


def test_round_trip_is_exact(original, written):
    back = read_dataset(written, validate=True)
    assert back.name == original.name and back.sensors == original.sensors and len(back) == len(original)
    np.testing.assert_array_equal(back.loop_truth, original.loop_truth)
    assert back.provenance["path"] == str(written.resolve())
    assert {k: v for k, v in back.provenance.items() if k != "path"} == dict(original.provenance)
    for a, b in zip(original.frames, back.frames, strict=True):
        assert b.index == a.index and b.stamp == a.stamp and b.camera == a.camera
        assert b.image.dtype == np.uint8 and np.array_equal(b.image, a.image)
        assert np.array_equal(b.scan.ranges, a.scan.ranges) and np.array_equal(b.scan.angles, a.scan.angles)
        assert b.scan.max_range == a.scan.max_range
        assert np.array_equal(b.odometry, _rebuilt(a.odometry))
        assert np.array_equal(b.ground_truth, _rebuilt(a.ground_truth))
    assert back.frames[-1].index == len(original) - 1


def test_images_are_rgb_on_disk(written, original):
    import cv2

    bgr = cv2.imread(str(written / "images" / "000003.png"))
    np.testing.assert_array_equal(bgr[..., ::-1], original.frames[3].image)


def test_any_sequence_is_written_with_only_the_sensors_it_has(tmp_path):
    rng = np.random.default_rng(1)
    frames = [Frame(index=k, stamp=0.1 * k + 1e-3 / 3, image=rng.integers(0, 256, (6, 9), dtype=np.uint8),
                    camera="pinhole", odometry=se2(0.1 * k, np.sqrt(2) * k, 0.3 * k - 1)) for k in range(4)]
    sequence = Sequence(name="grey", frames=frames, sensors=("image", "odometry"),
                        provenance={"n": np.int64(4)})
    back = read_dataset(write_dataset(sequence, tmp_path / "grey"))
    meta = json.loads((tmp_path / "grey" / "dataset.json").read_text())
    assert meta["sensors"] == ["image", "odometry"] and meta["loop_truth"] is False
    assert not (tmp_path / "grey" / "scans.csv").exists() and not (tmp_path / "grey" / "loops.csv").exists()
    assert back.loop_truth is None and back.provenance["n"] == 4
    for a, b in zip(frames, back.frames, strict=True):
        assert b.stamp == a.stamp and b.scan is None and b.ground_truth is None
        assert np.array_equal(b.image, a.image) and np.array_equal(b.odometry, _rebuilt(a.odometry))
    beams = np.array([-1.0, 0.0, 1.0])
    scans = [Frame(index=k, stamp=float(k), scan=LaserScan(np.full(3, 1.0 / 3), beams, 4.0))
             for k in range(2)]
    laser = Sequence(name="laser", frames=scans, sensors=("scan",))
    back = read_dataset(write_dataset(laser, tmp_path / "laser"))
    assert back.frames[1].image is None and back.frames[1].scan.ranges[0] == 1.0 / 3


def test_images_load_lazily_and_a_corrupt_one_names_its_file(dataset):
    (dataset / "images" / "000005.png").write_bytes(b"\x89PNG garbage, not an image")
    sequence = read_dataset(dataset)  # fine until the frame is accessed
    assert sequence.frames[4].image is not None
    with pytest.raises(DataError, match=r"000005\.png.*corrupt"):
        sequence.frames[5]
    with pytest.raises(DataError, match=r"000005\.png"):
        read_dataset(dataset, validate=True)


def test_missing_folder_and_files(tmp_path, dataset):
    with pytest.raises(DataError, match="nowhere.*does not exist"):
        read_dataset(tmp_path / "nowhere")
    (dataset / "frames.csv").unlink()
    with pytest.raises(DataError, match=r"frames\.csv: missing"):
        read_dataset(dataset)
    (dataset / "dataset.json").unlink()
    with pytest.raises(DataError, match=r"dataset\.json: missing"):
        read_dataset(dataset)


def test_empty_sequence(dataset, tmp_path):
    (dataset / "frames.csv").write_text(",".join(FRAMES_HEADER) + "\n")
    with pytest.raises(DataError, match=r"frames\.csv.*no frames"):
        read_dataset(dataset)
    with pytest.raises(DataError, match="no frames"):
        write_dataset(Sequence(name="empty", frames=[]), tmp_path / "empty")
    assert not (tmp_path / "empty").exists()


@pytest.mark.parametrize("file, line, edit, problem", [
    ("frames.csv", 5, lambda s: s.rsplit(",", 3)[0], r"frames\.csv:5: expected 8 fields, got 5"),
    ("frames.csv", 4, lambda s: s.replace(s.split(",")[5], "nan"), r"frames\.csv:4: column gt_x.*NaN"),
    ("frames.csv", 6, lambda s: s.replace(s.split(",")[1], "inf", 1), r"frames\.csv:6: column stamp.*inf"),
    ("frames.csv", 7, lambda s: s.replace(s.split(",")[1], "0.25", 1), r"frames\.csv:7: stamp 0\.25 is not"),
    ("frames.csv", 3, lambda s: "7" + s[1:], r"frames\.csv:3: index 7"),
    ("frames.csv", 8, lambda s: s.replace(s.split(",")[2], "x1", 1), r"frames\.csv:8: column odom_x: 'x1'"),
    ("scans.csv", 10, lambda s: s[: len(s) // 2].rsplit(",", 1)[0], r"scans\.csv:10: expected 362 fields"),
    ("scans.csv", 2, lambda s: s.replace(s.split(",")[7], "-1.0", 1), r"scans\.csv:2: ranges outside"),
    ("loops.csv", 1, lambda s: "query,match\n25,3", r"loops\.csv:2: loop \(25, 3\) out of range"),
    ("loops.csv", 1, lambda s: "query,match\n3,3", r"loops\.csv:2: loop \(3, 3\) out of range"),
    ("dataset.json", 3, lambda s: s + " oops", r"dataset\.json:3: invalid JSON"),
])
def test_bad_tables_name_the_file_and_line(dataset, file, line, edit, problem):
    _rewrite_line(dataset / file, line, edit)
    with pytest.raises(DataError, match=problem) as caught:
        read_dataset(dataset)
    assert "\n" not in str(caught.value)


def test_image_count_must_match_frames(dataset):
    (dataset / "images" / "000019.png").unlink()
    with pytest.raises(DataError, match=r"images: 19 images for 20 frames, first missing 000019\.png"):
        read_dataset(dataset)
    shutil.copy(dataset / "images" / "000000.png", dataset / "images" / "000019.png")
    shutil.copy(dataset / "images" / "000000.png", dataset / "images" / "000020.png")
    with pytest.raises(DataError, match="21 images for 20 frames"):
        read_dataset(dataset)


def test_refuses_to_overwrite_unless_asked(original, written, tmp_path):
    small = syn.generate(syn.SyntheticConfig(frames=3))
    target = shutil.copytree(written, tmp_path / "data")
    with pytest.raises(DataError, match="not empty"):
        write_dataset(small, target)
    assert len(read_dataset(target)) == 20
    write_dataset(small, target, overwrite=True)
    assert len(read_dataset(target)) == 3 and not (target / "images" / "000010.png").exists()
    (tmp_path / "fresh").mkdir()
    assert len(read_dataset(write_dataset(small, tmp_path / "fresh"))) == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data", "fresh"]


class _Failing(list):
    """Frames that fail part-way through, as a crashing renderer would."""

    def __getitem__(self, index):
        if index == 3:
            raise RuntimeError("renderer crashed")
        return super().__getitem__(index)


def test_failed_write_leaves_no_partial_output(original, tmp_path):
    frames = _Failing(original.frames[k] for k in range(5))
    with pytest.raises(RuntimeError, match="crashed"):
        write_dataset(Sequence(name="x", frames=frames), tmp_path / "out")
    assert list(tmp_path.iterdir()) == []
    mixed = [original.frames[0], Frame(index=1, stamp=1.0)]
    with pytest.raises(DataError, match="out: frame 1 has sensors"):
        write_dataset(Sequence(name="x", frames=mixed), tmp_path / "out")
    backwards = [Frame(index=0, stamp=1.0), Frame(index=1, stamp=0.5)]
    with pytest.raises(DataError, match="out: frame 1: .*after the previous stamp"):
        write_dataset(Sequence(name="x", frames=backwards), tmp_path / "out")
    plain = [Frame(index=0, stamp=0.0), Frame(index=1, stamp=1.0)]
    future = Sequence(name="x", frames=plain, loop_truth=np.ones((2, 2), dtype=bool))
    with pytest.raises(DataError, match="match >= query"):
        write_dataset(future, tmp_path / "out")
    assert list(tmp_path.iterdir()) == []


def test_written_dataset_feeds_self_similar_pairs(written):
    pairs = syn.self_similar_pairs(read_dataset(written))
    np.testing.assert_array_equal(pairs, syn.self_similar_pairs(CONFIG))
