"""What a new user trips on (issue 12): figures that agree with each other, and honest warnings."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
import pytest

import loopgraph
from loopgraph.backend.g2o import read_g2o
from loopgraph.eval.cli import main
from loopgraph.eval.outputs import run_metrics
from loopgraph.eval.run_config import MethodConfig, RunConfig, resolve_method
from loopgraph.frontend.methods import default_method


@pytest.fixture(scope="module")
def demo(tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("user") / "run"
    # fs, not the default appearance: fs hands the back end wrong candidates to reject (appearance,
    # with its odometry evidence, handed over 28 of which the back end rejected none)
    return loopgraph.process("synthetic", method="fs", dataset_options={"frames": 250}, out=out)


def test_graph_g2o_holds_only_the_accepted_loops(demo) -> None:
    graph = read_g2o(demo.out / "graph.g2o")
    accepted = int(demo.run.result.loop_accepted.sum())
    assert 0 < accepted < len(demo.run.graph.loops)  # some candidates were rejected
    assert len(graph.loops) == accepted
    pairs = zip(demo.run.graph.loops, demo.run.result.loop_accepted, strict=True)
    kept = {(c.i, c.j) for c, ok in pairs if ok}
    assert {(c.i, c.j) for c in graph.loops} == kept


def test_no_accepted_loop_gives_null_precision_and_zero_recall(tmp_path: Path) -> None:
    # min_score 1.0: fs accepts nothing, but the world has revisits
    config = {"dataset": {"frames": 250}, "method": {"name": "fs", "min_score": 1.0}}
    result = loopgraph.process(config=config, out=tmp_path / "run")
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert metrics["loops_accepted"] == 0
    assert metrics["loop_precision"] is None and metrics["loop_recall"] == 0.0
    assert result.metrics["frontend_loop_precision"] is None


def test_a_run_made_worse_than_odometry_warns(demo, capsys) -> None:
    run = demo.run
    rng = np.random.default_rng(0)
    spoiled = run.optimized.copy()
    spoiled[:, :2, 2] += rng.normal(0.0, 5.0, (len(spoiled), 2))  # far worse than the odometry
    metrics = run_metrics(demo.sequence, dataclasses.replace(run, optimized=spoiled))
    assert any("worse than its odometry" in w for w in metrics["warnings"])
    assert not any("worse" in w for w in demo.metrics["warnings"])


def test_the_method_is_picked_from_what_the_dataset_holds() -> None:
    assert default_method(("image", "scan", "odometry")) == "appearance"
    assert default_method(("scan", "odometry", "ground_truth")) == "laser-bayes"  # a CARMEN log
    with pytest.raises(ValueError, match="no loop-closure method"):
        default_method(("odometry",))
    assert resolve_method(RunConfig(), ("scan", "odometry")).method.name == "laser-bayes"
    named = resolve_method(dataclasses.replace(RunConfig(), method=MethodConfig("fs")), ())
    assert named.method.name == "fs"


def test_reference_odometry_of_a_carmen_log_is_flagged(demo) -> None:
    sequence = dataclasses.replace(demo.sequence, provenance={"kind": "carmen", "odometry": "log"})
    metrics = run_metrics(sequence, demo.run)
    assert any("replays the log's corrected poses" in w for w in metrics["warnings"])


def test_evaluate_json_has_no_bare_nan(tmp_path: Path, capsys) -> None:
    # two poses: no RPE segment of the default KITTI lengths, whose drift is NaN
    rows = "0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n"
    (tmp_path / "a.tum").write_text(rows)
    (tmp_path / "b.tum").write_text(rows)
    assert main(["evaluate", str(tmp_path / "a.tum"), str(tmp_path / "b.tum"), "--json"]) == 0
    text = capsys.readouterr().out
    assert "NaN" not in text
    json.loads(text)  # strict JSON


def test_every_accepted_loop_shows_in_the_topological_map(demo) -> None:
    from loopgraph.backend.topology import read_graphml

    topology = read_graphml(demo.out / "topology.graphml")
    in_places = sum(int(d["loops"]) for _, d in topology.graph.nodes(data=True))
    on_edges = sum(int(d["loops"]) for _, _, d in topology.graph.edges(data=True))
    assert in_places + on_edges == demo.metrics["loops_accepted"] > 0


def test_version_and_help_list_the_choices(capsys) -> None:
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0 and capsys.readouterr().out.startswith("loopgraph ")
    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    assert "``" not in text  # no RST literals in the terminal
    with pytest.raises(SystemExit):
        main(["process", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    from loopgraph.frontend.methods import REGISTRY

    text = text.replace("- ", "-")  # argparse wraps lines at hyphens
    assert ", ".join(sorted(REGISTRY)) in text and "pcm+switchable" in text
    from loopgraph.backend.config import BackendConfig

    # the default the help states is the one a run gets
    assert f"(default {BackendConfig().robust})" in text


def test_evaluate_tells_kitti_files_by_themselves(shared_data: Path, capsys) -> None:
    folder = shared_data / "trajectories" / "kitti"
    est, ref = str(folder / "KITTI_00_ORB.txt"), str(folder / "KITTI_00_gt.txt")
    assert main(["evaluate", est, ref, "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["poses"] == 4541
    told = loopgraph.evaluate(folder / "KITTI_00_ORB.txt", folder / "KITTI_00_gt.txt", format="kitti")
    assert figures["ate"]["rmse"] == pytest.approx(told["ate"]["rmse"])


def test_carmen_warnings_are_printed_once(shared_data: Path, caplog) -> None:
    with caplog.at_level("WARNING"):
        assert main(["info", str(shared_data / "carmen" / "aces-corrected.log.gz")]) == 0
    messages = [r.getMessage() for r in caplog.records]
    assert len(messages) == len(set(messages))


def test_view_without_a_display_says_how_to_open_the_file(tmp_path: Path, monkeypatch, capsys) -> None:
    (tmp_path / "recording.rrd").write_bytes(b"")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    assert main(["view", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--web-viewer" in err and "recording.rrd" in err and "not on PATH" not in err


def test_simulate_folders_get_normal_modes_and_cli_wording(tmp_path: Path, capsys) -> None:
    import stat

    out = tmp_path / "world"
    assert main(["simulate", "--out", str(out), "--frames", "5"]) == 0
    mask = os.umask(0o022)
    os.umask(mask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o777 & ~mask
    assert all(stat.S_IMODE(p.stat().st_mode) in (0o666 & ~mask, 0o777 & ~mask) for p in out.rglob("*"))
    assert main(["simulate", "--out", str(out), "--frames", "5"]) == 2
    err = capsys.readouterr().err
    assert "--overwrite" in err and "overwrite=True" not in err


def test_overwriting_a_read_only_folder_leaves_nothing_behind(tmp_path: Path) -> None:
    out = tmp_path / "ro_dir"
    (out / "inner").mkdir(parents=True)
    (out / "inner" / "old.txt").write_text("old")
    os.chmod(out / "inner", 0o555)
    try:
        assert main(["simulate", "--out", str(out), "--frames", "5", "--overwrite"]) == 0
    finally:
        for path in tmp_path.rglob("*"):
            if path.is_dir():
                os.chmod(path, 0o755)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ro_dir"]
    assert not (out / "inner").exists()


def test_optimize_takes_a_runs_loops_csv_as_candidates(demo, tmp_path: Path) -> None:
    # the run's graph.g2o holds the accepted loops; its loops.csv every candidate, rejected included
    out = tmp_path / "again"
    args = ["optimize", str(demo.out / "graph.g2o"), "--candidates", str(demo.out / "loops.csv")]
    assert main([*args, "--robust", "gnc", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["loops"] == demo.metrics["loops_accepted"] + demo.metrics["loops_proposed"]
    # the rejected candidates are rejected again; the accepted ones (now twice) kept
    assert metrics["loops_accepted"] == 2 * demo.metrics["loops_accepted"]
