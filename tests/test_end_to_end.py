"""The whole slice on the default synthetic world, through the command line."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from loopgraph.eval.cli import main
from loopgraph.eval.outputs import OUTPUT_FILES
from loopgraph.eval.recording import read_recording_summary


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """The README's demo: default world, default seed, default method (appearance), with a recording."""
    out = tmp_path_factory.mktemp("demo")
    recording = out / "recording.rrd"
    code = main(["process", "synthetic", "--out", str(out), "--save", str(recording), "--no-progress"])
    assert code == 0
    return out, recording, json.loads((out / "metrics.json").read_text())


def test_demo_writes_every_output(demo):
    out, recording, metrics = demo
    for name in OUTPUT_FILES.values():  # the synthetic world has ground truth: every file is there
        assert (out / name).is_file(), name
    assert recording.is_file()
    leftovers = [p.name for p in out.iterdir() if p.name.startswith(".") or p.suffix == ".tmp"]
    assert leftovers == []
    for key in ("frames", "seconds", "loops_accepted", "ate_rmse_odometry", "ate_rmse_optimized",
                "loop_precision", "loop_recall"):
        assert key in metrics


def test_demo_halves_the_drift_without_a_false_loop(demo):
    _, _, metrics = demo
    assert metrics["ate_rmse_optimized"] <= 0.5 * metrics["ate_rmse_odometry"]
    assert metrics["loop_precision"] == 1.0
    assert metrics["loops_accepted"] > 0 and metrics["loop_recall"] > 0.3


def test_trajectories_and_loops_are_consistent(demo):
    out, _, metrics = demo
    rows = np.loadtxt(out / "trajectory_optimized.tum")
    assert rows.shape == (metrics["frames"], 8)
    odometry = np.loadtxt(out / "trajectory_odometry.tum")
    np.testing.assert_array_equal(rows[:, 0], odometry[:, 0])
    loops = np.genfromtxt(out / "loops.csv", delimiter=",", names=True)
    assert int(loops["accepted"].sum()) == metrics["loops_accepted"]
    # Every accepted loop is correct: that is what loop_precision 1.0 means, row by row.
    assert np.all(loops["correct"][loops["accepted"] == 1] == 1)


def test_recording_holds_the_run(demo):
    _, recording, metrics = demo
    summary = read_recording_summary(recording)
    entities = summary["entities"]
    for path in ("world/odometry", "world/optimized", "world/ground_truth", "world/loops/accepted",
                 "world/topology", "camera/panorama"):
        assert any(e.strip("/").startswith(path) for e in entities), path
    assert summary["counts"]["camera/panorama"] == metrics["frames"]


def test_written_config_reproduces_the_run(demo, tmp_path):
    out, _, metrics = demo
    text = (out / "config.toml").read_text()
    assert 'name = "appearance"' in text and "seed = 0" in text
    again = tmp_path / "again"
    config = out / "config.toml"
    assert main(["process", "synthetic", "--config", str(config), "--out", str(again), "--no-progress"]) == 0
    rerun = json.loads((again / "metrics.json").read_text())
    for key in ("frames", "loops_accepted", "ate_rmse_optimized", "loop_precision", "loop_recall"):
        assert rerun[key] == metrics[key], key
    assert (again / "config.toml").read_text() == text


@pytest.mark.parametrize("case", ["missing", "corrupt", "empty"])
def test_bad_dataset_is_one_line_and_leaves_no_output(case, tmp_path, capsys):
    from loopgraph.frontend.datasets.folder import write_dataset
    from loopgraph.frontend.datasets.synthetic import SyntheticConfig, generate

    dataset = tmp_path / "data"
    if case != "missing":
        write_dataset(generate(SyntheticConfig(frames=12)), dataset)
    if case == "corrupt":
        bad = sorted((dataset / "images").iterdir())[5]
        bad.write_bytes(b"not a png at all")
    if case == "empty":
        for image in (dataset / "images").iterdir():
            image.unlink()
        lines = (dataset / "frames.csv").read_text().splitlines()
        (dataset / "frames.csv").write_text(lines[0] + "\n")
        (dataset / "scans.csv").write_text("")
        (dataset / "loops.csv").write_text("query,match\n")
    out = tmp_path / "out"
    code = main(["process", str(dataset), "--out", str(out), "--save", str(out / "r.rrd"), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert len(err) == 1 and err[0].startswith("loopgraph: error: ")
    expected = {"missing": "data", "corrupt": bad.name if case == "corrupt" else "", "empty": "data"}[case]
    assert expected in err[0]
    assert not out.exists() or not any(out.iterdir())


@pytest.mark.skipif(os.name != "posix", reason="uses a POSIX path")
def test_view_without_recording_is_a_clear_error(tmp_path, capsys):
    assert main(["view", str(tmp_path)]) == 2
    assert "no .rrd" in capsys.readouterr().err
