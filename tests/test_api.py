"""The library API: ``loopgraph.process`` / ``optimize`` / ``evaluate`` and the run folder rules."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

import loopgraph
from loopgraph.backend.g2o import write_g2o
from loopgraph.eval.cli import main
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.types import Trajectory

FRAMES = {"frames": 250}  # the first revisits come before frame 250


class Events:
    """An observer that records the events it hears."""

    def __init__(self, fail_at: int | None = None) -> None:
        self.names: list[str] = []
        self.finished: dict | None = None
        self.fail_at = fail_at

    def on_start(self, sequence, config) -> None:
        self.names.append("start")

    def on_detection(self, detection) -> None:
        if detection.query == self.fail_at:
            raise KeyboardInterrupt
        self.names.append("detection")

    def on_optimized(self, graph, result) -> None:
        self.names.append("optimized")

    def on_finished(self, outputs) -> None:
        self.names.append("finished")
        self.finished = outputs


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("api") / "run"
    events = Events()
    result = loopgraph.process("synthetic", dataset_options=FRAMES, out=out, observers=[events])
    return result, events


def test_process_returns_the_run_and_writes_the_folder(demo) -> None:
    result, events = demo
    assert result.out.is_dir()
    assert result.metrics["frames"] == 250
    assert result.metrics["ate_rmse_optimized"] < result.metrics["ate_rmse_odometry"]
    assert result.config.dataset.options.frames == 250
    assert {p.name for p in result.out.iterdir()} >= {"config.toml", "metrics.json", "loops.csv", "graph.g2o"}
    # the pipeline itself sends on_finished, last, with what was written
    assert events.names[0] == "start" and events.names[-1] == "finished"
    assert events.names.count("detection") == 250
    assert events.finished["metrics"] == result.metrics and events.finished["out"] == str(result.out)


def test_in_memory_run_equals_the_written_one(demo) -> None:
    result, _ = demo
    again = loopgraph.process(config=result.config)
    assert again.out is None
    for key in ("ate_rmse_optimized", "loops_accepted", "loop_precision", "loop_recall"):
        assert again.metrics[key] == result.metrics[key]


def test_config_alone_reproduces_the_run_byte_for_byte(demo, tmp_path: Path) -> None:
    result, _ = demo
    new = tmp_path / "again"
    args = ["process", "--config", str(result.out / "config.toml"), "--out", str(new), "--no-progress"]
    assert main(args) == 0
    for name in ("config.toml", "loops.csv", "graph.g2o", "topology.graphml", "trajectory_optimized.tum"):
        assert (new / name).read_bytes() == (result.out / name).read_bytes(), name


def test_outputs_get_the_modes_open_would_give(demo) -> None:
    result, _ = demo
    mask = os.umask(0o022)
    os.umask(mask)
    for path in result.out.iterdir():
        assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask, path.name
    assert stat.S_IMODE(result.out.stat().st_mode) == 0o777 & ~mask


def test_non_empty_out_is_refused_unless_overwrite(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "stale.rrd").write_text("old")
    with pytest.raises(DataError, match="not empty"):
        loopgraph.process("synthetic", dataset_options={"frames": 5}, out=out)
    loopgraph.process("synthetic", dataset_options={"frames": 60}, out=out, overwrite=True)
    assert not (out / "stale.rrd").exists()  # nothing stale survives
    assert (out / "metrics.json").is_file()
    assert [p.name for p in tmp_path.iterdir()] == ["run"]  # no staged or old folder left


def test_bad_out_is_reported_before_any_processing(tmp_path: Path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    # the dataset does not exist either: the output folder is checked first
    code = main(["process", str(tmp_path / "missing"), "--out", str(blocker / "run"), "--no-progress"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "is a file" in err and "\n" not in err
    save = ["--save", str(blocker / "r.rrd")]
    assert main(["process", "synthetic", "--out", str(tmp_path / "ok"), *save]) == 2
    assert not (tmp_path / "ok").exists()


def test_an_interrupted_run_leaves_nothing(tmp_path: Path) -> None:
    out, recording = tmp_path / "run", tmp_path / "elsewhere" / "rec.rrd"
    with pytest.raises(KeyboardInterrupt):
        loopgraph.process(
            "synthetic", dataset_options={"frames": 30}, out=out, recording=recording, observers=[Events(20)]
        )
    assert not out.exists()
    assert [p for p in tmp_path.rglob("*") if p.is_file()] == []


def test_optimize_and_evaluate(tmp_path: Path) -> None:
    from tests.backend.test_robust import scenario

    s = scenario()
    write_g2o(s.graph, tmp_path / "g.g2o")
    solved = loopgraph.optimize(tmp_path / "g.g2o", robust="pcm+gnc", out=tmp_path / "o")
    np.testing.assert_array_equal(solved.result.loop_accepted, ~s.is_outlier)
    assert solved.metrics["robust"] == "pcm+gnc"
    assert (tmp_path / "o" / "loops.csv").read_text().splitlines()[0].startswith("query,match,score")
    same = loopgraph.optimize(s.graph, robust="pcm+gnc")
    np.testing.assert_allclose(same.result.poses, solved.result.poses, atol=1e-9)
    stamps = np.arange(len(s.truth), dtype=float)
    lift = np.tile(np.eye(4), (len(s.truth), 1, 1))
    lift[:, :2, :2], lift[:, :2, 3] = s.truth[:, :2, :2], s.truth[:, :2, 2]
    shifted = lift.copy()
    shifted[:, 0, 3] += 1.0
    figures = loopgraph.evaluate(Trajectory(stamps, shifted), Trajectory(stamps, lift), align="none")
    assert figures["ate"]["rmse"] == pytest.approx(1.0)
    assert loopgraph.evaluate(Trajectory(stamps, shifted), Trajectory(stamps, lift))["ate"]["rmse"] < 1e-9
