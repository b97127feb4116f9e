"""Bring your own run: convert images + TUM poses into a dataset folder, check it, use it."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import cv2
import numpy as np
import pytest

import loopgraph
from loopgraph.eval.cli import main
from loopgraph.frontend.datasets.folder import dataset_problems, write_dataset
from loopgraph.frontend.datasets.synthetic import SyntheticConfig, generate

REPO = Path(__file__).resolve().parents[1]


def _converter():
    path = REPO / "scripts" / "images_to_dataset.py"
    spec = importlib.util.spec_from_file_location("images_to_dataset", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def own_run(tmp_path: Path) -> Path:
    """60 synthetic panoramas saved as JPEG files named by time, with TUM odometry and truth."""
    sequence = generate(SyntheticConfig(frames=60, seed=3))
    images = tmp_path / "images"
    images.mkdir()
    lines = {"odom": [], "gt": []}
    for frame in sequence.frames:
        stamp = 1000.0 + frame.stamp
        cv2.imwrite(str(images / f"{stamp:.3f}.jpg"), cv2.cvtColor(frame.image, cv2.COLOR_RGB2BGR))
        for key, T in (("odom", frame.odometry), ("gt", frame.ground_truth)):
            yaw = np.arctan2(T[1, 0], T[0, 0])
            lines[key].append(f"{stamp:.3f} {T[0, 2]} {T[1, 2]} 0 0 0 {np.sin(yaw / 2)} {np.cos(yaw / 2)}")
    for key, rows in lines.items():
        (tmp_path / f"{key}.tum").write_text("\n".join(rows) + "\n")
    return tmp_path


def test_converter_writes_a_dataset_that_info_process_and_detect_accept(own_run: Path, capsys) -> None:
    out = own_run / "dataset"
    args = [str(own_run / "images"), "--out", str(out), "--camera", "equirectangular"]
    args += ["--odometry", str(own_run / "odom.tum"), "--ground-truth", str(own_run / "gt.tum")]
    assert _converter().main(args) == 0
    assert dataset_problems(out) == []
    assert main(["info", str(out)]) == 0
    assert "frames                     60" in capsys.readouterr().out
    sequence = loopgraph.process(out).sequence
    assert len(sequence) == 60 and sequence.sensors == ("image", "odometry", "ground_truth")
    reference = generate(SyntheticConfig(frames=60, seed=3))
    np.testing.assert_allclose(sequence.frames[59].ground_truth, reference.frames[59].ground_truth, atol=1e-9)
    assert sequence.frames[0].stamp == pytest.approx(1000.0)


def test_converter_names_an_image_without_a_pose(own_run: Path, capsys) -> None:
    rows = (own_run / "gt.tum").read_text().splitlines()
    (own_run / "gt.tum").write_text("\n".join(rows[:30]) + "\n")
    args = [str(own_run / "images"), "--out", str(own_run / "d"), "--ground-truth", str(own_run / "gt.tum")]
    assert _converter().main(args) == 2
    err = capsys.readouterr().err
    assert "gt.tum" in err and "no pose within" in err and "1015.000.jpg" in err
    assert not (own_run / "d").exists()


def test_info_names_every_problem_of_a_folder(tmp_path: Path, capsys) -> None:
    folder = write_dataset(generate(SyntheticConfig(frames=8)), tmp_path / "world")
    (folder / "images" / "000003.png").write_bytes(b"not a png")
    (folder / "images" / "000005.png").unlink()
    frames = (folder / "frames.csv").read_text().splitlines()
    frames[4] = frames[4].replace(frames[4].split(",")[1], "nan", 1)
    (folder / "frames.csv").write_text("\n".join(frames) + "\n")
    scans = (folder / "scans.csv").read_text().splitlines()
    (folder / "scans.csv").write_text("\n".join(scans[:-1]) + "\n")
    problems = dataset_problems(folder)
    text = "\n".join(problems)
    assert len(problems) == 4, text
    assert "frames.csv:5" in text and "scans.csv" in text and "000003.png" in text and "000005.png" in text
    assert main(["info", str(folder)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0].endswith("4 problem(s)") and len(err) == 5
