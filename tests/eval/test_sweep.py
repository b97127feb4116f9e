"""``loopgraph sweep``: spec checks, cells, Dask = serial, a killed worker, resuming, failures, time limit."""

from __future__ import annotations

import csv
import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest

from loopgraph.eval.cli import main
from loopgraph.eval.sweep import expand_cells, read_spec, run_sweep
from loopgraph.eval.sweep.cells import code_version
from loopgraph.frontend.errors import DataError

# tiny process cells: 2 seeds x 2 robust options of a 60-frame synthetic world
SPEC = """\
[sweep]
kind = "process"
datasets = ["synthetic"]
methods = ["fs"]
seeds = [3, 5]
[sweep.grid]
"backend.robust" = ["gnc", "cauchy"]
[dataset]
frames = {frames}
"""
TIMINGS = ("seconds", "seconds_frontend", "seconds_backend", "ms_per_frame_mean")


def _spec(folder: Path, text: str, name: str = "spec.toml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(text)
    return path


def _figures(records: list[dict]) -> dict[str, dict]:
    """Each cell's metrics without its timings, by cell id."""
    return {r["id"]: {k: v for k, v in r["metrics"].items() if k not in TIMINGS} for r in records}


def _rows(out: Path) -> list[dict]:
    with open(out / "results.csv", newline="") as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def serial_sweep(tmp_path_factory):
    """The 4-cell spec run serially (the reference the other runs are compared with)."""
    folder = tmp_path_factory.mktemp("sweep")
    spec = read_spec(_spec(folder, SPEC.format(frames=60)))
    return spec, folder / "serial", run_sweep(spec, folder / "serial", serial=True)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[dataset]\nframes = 60\n", "no [sweep] table"),
        ('[sweep]\nkind = "fly"\n', "sweep.kind"),
        ('[sweep]\nmethod = ["fs"]\n', "sweep.method"),
        ("[sweep]\nseeds = []\n", "sweep.seeds"),
        ('[sweep]\nseeds = ["a"]\n', "sweep.seeds"),
        ('[sweep.grid]\n"robust" = ["gnc"]\n', "'robust' must be dotted"),
        ('[sweep.grid]\n"solver.robust" = ["gnc"]\n', "not [solver]"),
        ('[sweep.grid]\n"method.name" = ["fs"]\n', "sweep.methods"),
        ('[sweep.grid]\n"backend.robust" = "gnc"\n', "'backend.robust' must be a non-empty list"),
        ("[sweep]\ntime_limit = -1\n", "sweep.time_limit"),
        ("[sweep]\n[backnd]\nrobust = 1\n", "unknown table [backnd]"),
    ],
)
def test_spec_errors_name_the_file_and_the_key(tmp_path, text, needle):
    path = _spec(tmp_path, text)
    with pytest.raises(DataError) as caught:
        read_spec(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: ") and needle in message and "\n" not in message


def test_bad_values_are_found_before_any_cell_runs(tmp_path, capsys):
    path = _spec(tmp_path, SPEC.format(frames=60).replace('"cauchy"', '"cauchie"'))
    with pytest.raises(DataError, match=r"spec.toml: cell \(.*backend.robust = 'cauchie'.*\): .*cauchie"):
        expand_cells(read_spec(path))
    assert main(["sweep", str(path), "--out", str(tmp_path / "out"), "--serial"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"loopgraph: error: {path}: cell (")
    assert not (tmp_path / "out").exists()


def test_the_issue_spec_as_written_expands_to_its_four_cells(tmp_path):
    cells = expand_cells(read_spec(_spec(tmp_path, SPEC.format(frames=200))))
    assert [c.axes for c in cells] == [
        {"dataset": "synthetic", "method": "fs", "backend.robust": robust, "seed": seed}
        for robust in ("gnc", "cauchy")
        for seed in (3, 5)
    ]
    for cell in cells:
        config = cell.job["config"]
        assert config["dataset"]["frames"] == 200 and config["dataset"]["seed"] == cell.axes["seed"]
        assert config["method"]["name"] == "fs" and config["backend"]["robust"] == cell.axes["backend.robust"]


def test_cells_are_the_product_and_their_identity_is_the_effective_configuration(tmp_path):
    cells = expand_cells(read_spec(_spec(tmp_path, SPEC.format(frames=60))))
    assert [(c.axes["backend.robust"], c.axes["seed"]) for c in cells] == [
        ("gnc", 3), ("gnc", 5), ("cauchy", 3), ("cauchy", 5)
    ]  # fmt: skip
    assert all(c.axes["dataset"] == "synthetic" and c.axes["method"] == "fs" for c in cells)
    assert len({c.id for c in cells}) == 4
    assert all(c.job["config"]["dataset"]["frames"] == 60 for c in cells)
    # the default spelled out is the same effective configuration: the same cells
    explicit = SPEC.format(frames=60) + "[outputs]\nloop_tolerance = 0\n"
    assert [c.id for c in expand_cells(read_spec(_spec(tmp_path, explicit, "b.toml")))] == [
        c.id for c in cells
    ]
    # another value, or other code, is another cell
    other = expand_cells(read_spec(_spec(tmp_path, SPEC.format(frames=61), "c.toml")))
    assert not {c.id for c in other} & {c.id for c in cells}
    assert not {c.id for c in expand_cells(read_spec(tmp_path / "spec.toml"), code="0+other")} & {
        c.id for c in cells
    }
    assert code_version().startswith("0.1.0+")


def test_serial_sweep_writes_run_folders_and_one_table(serial_sweep):
    spec, out, result = serial_sweep
    assert result.ran == 4 and [r["status"] for r in result.records] == ["ok"] * 4
    for cell, record in zip(result.cells, result.records, strict=True):
        run = out / "cells" / cell.name / "run"
        # the run folder is what `loopgraph process` writes, its metrics those of the record
        assert json.loads((run / "metrics.json").read_text()) == record["metrics"]
        assert (run / "config.toml").is_file() and (run / "trajectory_optimized.tum").is_file()
    rows = _rows(out)
    assert [r["cell"] for r in rows] == [c.id for c in result.cells]
    assert [(r["backend.robust"], r["seed"]) for r in rows] == [
        ("gnc", "3"), ("gnc", "5"), ("cauchy", "3"), ("cauchy", "5")
    ]  # fmt: skip
    for row, record in zip(rows, result.records, strict=True):
        assert float(row["ate_rmse_optimized"]) == pytest.approx(record["metrics"]["ate_rmse_optimized"])
        assert row["robust"] == row["backend.robust"]  # the run solved with the swept option
    report = (out / "report.md").read_text()
    assert "## Means over seeds" in report and "## By `backend.robust`" in report
    assert (out / "plot_backend.robust.png").stat().st_size > 1000


def test_two_worker_local_cluster_gives_the_serial_figures(serial_sweep, tmp_path):
    spec, _, serial = serial_sweep
    distributed = run_sweep(spec, tmp_path / "dask", workers=2)
    assert distributed.ran == 4 and [r["status"] for r in distributed.records] == ["ok"] * 4
    assert _figures(distributed.records) == _figures(serial.records)
    assert [r["metrics"]["seconds"] > 0 for r in distributed.records] == [True] * 4


def test_resuming_skips_done_cells_and_never_reads_half_written_ones(serial_sweep, tmp_path, capsys):
    import shutil

    spec, out, serial = serial_sweep
    copy = tmp_path / "copy"
    shutil.copytree(out, copy)
    assert main(["sweep", str(spec.path), "--out", str(copy), "--serial"]) == 0
    captured = capsys.readouterr()
    assert "4 cells, 4 done before, 0 to run" in captured.err and "4 ok, 0 failed" in captured.out
    # a killed attempt's staged folder, and a cell whose folder is gone
    gone = serial.cells[1]
    shutil.move(copy / "cells" / gone.name, copy / "cells" / f".{gone.name}.0123456789ab.part")
    (copy / "cells" / f".{gone.name}.0123456789ab.part" / "result.json").write_text("{half")
    again = run_sweep(spec, copy, serial=True)
    assert again.ran == 1 and _figures(again.records) == _figures(serial.records)
    assert sorted(p.name for p in (copy / "cells").iterdir()) == sorted(c.name for c in serial.cells)


def test_failing_and_timed_out_cells_are_recorded_and_the_sweep_goes_on(serial_sweep, tmp_path):
    (tmp_path / "broken.log").write_text("this is not a CARMEN log\n")
    text = '[sweep]\ndatasets = ["broken.log", {source = "synthetic", "dataset.frames" = 60}]\n'
    path = _spec(tmp_path, text)
    spec = read_spec(path)
    result = run_sweep(spec, tmp_path / "out", serial=True)
    failed, ok = result.records
    assert failed["status"] == "failed" and "broken.log" in failed["error"] and "\n" not in failed["error"]
    assert (
        (tmp_path / "out" / "cells" / result.cells[0].name / "error.txt").read_text().startswith("Traceback")
    )
    assert ok["status"] == "ok" and ok["metrics"]["frames"] > 0
    rows = _rows(tmp_path / "out")
    assert [r["status"] for r in rows] == ["failed", "ok"] and rows[0]["error"] == failed["error"]
    assert "## Failed or timed out" in (tmp_path / "out" / "report.md").read_text()
    # a failed cell is not rerun unless asked (same configuration, same code: same failure)
    assert run_sweep(spec, tmp_path / "out", serial=True).ran == 0

    # a time limit no cell can meet: every cell is recorded as timed out, the sweep finishes
    text = SPEC.format(frames=60).replace("[sweep]\n", "[sweep]\ntime_limit = 0.2\n").replace("[3, 5]", "[3]")
    spec = read_spec(_spec(tmp_path, text, "t.toml"))
    timed = run_sweep(spec, tmp_path / "timed", serial=True)
    assert [r["status"] for r in timed.records] == ["timed out"] * 2
    assert {r["error"] for r in timed.records} == {"timed out (> 0.2 s)"}
    assert not (tmp_path / "timed" / "cells" / timed.cells[0].name / "run").exists()
    # with time to finish, the cell's child process gives the in-process figures
    retried = run_sweep(spec, tmp_path / "timed", serial=True, retry_failed=True, time_limit=120)
    assert retried.ran == 2 and [r["status"] for r in retried.records] == ["ok"] * 2
    reference = _figures(serial_sweep[2].records)
    assert _figures(retried.records) == {c.id: reference[c.id] for c in retried.cells}


def test_a_worker_killed_mid_sweep_loses_no_cell(serial_sweep, tmp_path):
    from distributed import Client

    from loopgraph.eval.sweep.runner import local_cluster

    spec, _, serial = serial_sweep
    out = tmp_path / "killed"
    cluster = local_cluster(2)
    client = Client(cluster)
    outcome: dict = {}
    runner = threading.Thread(
        target=lambda: outcome.update(result=run_sweep(spec, out, scheduler=cluster.scheduler_address))
    )
    try:
        pids = client.run(os.getpid)
        runner.start()
        victim, deadline = None, time.monotonic() + 120
        while victim is None and time.monotonic() < deadline:
            # a worker with a cell under way (its staged folder exists): kill its process
            busy = [w for w, keys in client.processing().items() if keys]
            if busy and any((out / "cells").glob(".*.part")):
                victim = busy[0]
            time.sleep(0.02)
        assert victim is not None, "no cell started"
        os.kill(pids[victim], signal.SIGKILL)
        runner.join(180)
        assert not runner.is_alive()
    finally:
        client.close()
        cluster.close()
    result = outcome["result"]
    assert [r["status"] for r in result.records] == ["ok"] * 4
    assert _figures(result.records) == _figures(serial.records)
    # every cell once: one finished folder each, one row each; running again does nothing
    assert sorted(p.name for p in (out / "cells").iterdir() if not p.name.startswith(".")) == sorted(
        c.name for c in serial.cells
    )
    assert sorted(r["cell"] for r in _rows(out)) == sorted(c.id for c in serial.cells)
    assert run_sweep(spec, out, serial=True).ran == 0


def test_optimize_cells_score_as_the_robust_benchmark_and_give_its_tables(tmp_path):
    """A spoiled-graph sweep: the robust benchmark's figures, and its report from the sweep."""
    import numpy as np

    from loopgraph.backend.g2o import write_g2o
    from loopgraph.backend.graph_datasets import read_pose_graph
    from loopgraph.backend.gtsam_adapter import optimize
    from loopgraph.backend.solve import solve_robust
    from loopgraph.eval.benchmarking.robust_cells import precision_recall
    from loopgraph.eval.benchmarking.robust_report import summary
    from loopgraph.eval.benchmarking.wrong_loops import add_outliers
    from loopgraph.eval.metrics import ate_rmse
    from tests.backend.test_robust import scenario

    write_g2o(scenario(0, planted=()).graph, tmp_path / "square.g2o")
    text = (
        '[sweep]\nkind = "optimize"\ndatasets = ["square.g2o"]\nmethods = ["cauchy", "pcm+gnc"]\n'
        'seeds = [1, 2]\nreport = "robust"\n[sweep.grid]\n"outliers.count" = [0, 6]\n'
        '[outliers]\nkind = "grouped"\n'
    )
    spec = read_spec(_spec(tmp_path, text))
    result = run_sweep(spec, tmp_path / "out", serial=True)
    # the outlier-free level is one cell per option, whatever the seed
    axes = [(r["axes"]["method"], r["axes"]["outliers.count"], r["axes"]["seed"]) for r in result.records]
    assert axes == [
        ("cauchy", 0, 1), ("cauchy", 6, 1), ("cauchy", 6, 2), ("pcm+gnc", 0, 1), ("pcm+gnc", 6, 1),
        ("pcm+gnc", 6, 2),
    ]  # fmt: skip
    graph = read_pose_graph(tmp_path / "square.g2o")
    reference = optimize(graph, "none").poses  # no truth in a g2o file: the clean solve
    for record in result.records:
        count, seed = record["axes"]["outliers.count"], record["axes"]["seed"]
        spoiled, is_outlier = add_outliers(graph, count, "grouped", seed if count else 0)
        solved = solve_robust(spoiled, record["axes"]["method"])
        m = record["metrics"]
        assert m["ate"] == pytest.approx(ate_rmse(solved.poses, reference), rel=1e-9, abs=1e-12)
        assert (m["precision"], m["recall"]) == precision_recall(solved.loop_accepted, is_outlier)
        assert m["loops"] == len(spoiled.loops) and m["robust"] == record["axes"]["method"]
    table, clean = summary(tmp_path / "out" / "robust" / "cells")
    assert set(clean) == {"square"} and not clean["square"]["has_truth"]
    by = {(r["option"], r["outliers"]): r for r in table}
    for option in ("cauchy", "pcm+gnc"):
        ates = [r["metrics"]["ate"] for r in result.records if r["axes"]["method"] == option]
        assert by[(option, 0)]["ate_mean"] == pytest.approx(ates[0])
        assert by[(option, 6)]["ate_mean"] == pytest.approx(np.mean(ates[1:]))
        assert by[(option, 6)]["seeds"] == 2
    page = (tmp_path / "out" / "robust" / "bench_robust.md").read_text()
    assert "### square" in page and "| pcm+gnc |" in page
    assert (tmp_path / "out" / "robust" / "bench_robust_grouped.png").is_file()


def test_the_gtsam_wheels_graphs_are_sweep_datasets(tmp_path):
    """sphere2500 and city10000 are named like the Vertigo graphs; the cell loads the wheel's files."""
    from loopgraph.eval.sweep.jobs import benchmark_graph

    text = '[sweep]\nkind = "optimize"\ndatasets = ["sphere2500"]\nmethods = ["none"]\nseeds = [0]\n'
    (cell,) = expand_cells(read_spec(_spec(tmp_path, text)))
    assert cell.job["graph"] == {"name": "sphere2500", "wheel": "sphere2500"}
    bench = benchmark_graph(cell.job["graph"])
    assert len(bench.graph) == 2500 and bench.truth.shape == (2500, 4, 4)


def test_detect_cells_give_the_loop_benchmark_table(tmp_path):
    text = (
        '[sweep]\nkind = "detect"\nmethods = ["fs"]\nreport = "loops"\ndatasets = [\n'
        '  {name = "synthetic-0", source = "synthetic", "dataset.seed" = 0, "dataset.frames" = 60,'
        ' "detect.min_gap" = 40},\n]\n'
    )
    result = run_sweep(read_spec(_spec(tmp_path, text)), tmp_path / "out", serial=True)
    (record,) = result.records
    m = record["metrics"]
    assert record["status"] == "ok" and m["min_gap_frames"] == 40 and m["frames"] == 60
    page = (tmp_path / "out" / "loops.md").read_text()
    expected = f"{100 * m['recall_at_100_precision']:.1f} % · {m['pr_auc']:.3f} · "
    assert "| method | synthetic-0 |" in page and f"| fs | {expected}" in page


def test_cells_go_longest_expected_first_from_earlier_records(serial_sweep, tmp_path):
    """Earlier records of the same axes (another code version) give the order; unknown cells lead."""
    import shutil

    from loopgraph.eval.sweep.runner import expected_seconds, submission_order

    spec, out, serial = serial_sweep
    history = tmp_path / "history"
    shutil.copytree(out, history)
    cells = expand_cells(spec, code="0+other")  # the same axes under other code: other ids
    assert not {c.id for c in cells} & {c.id for c in serial.cells}
    by_axes = {json.dumps(r["axes"], sort_keys=True): r["cell_seconds"] for r in serial.records}
    expected = expected_seconds(cells, history)
    assert expected == {c.id: by_axes[json.dumps(c.axes, sort_keys=True)] for c in cells}
    # a timed-out record counts as its limit; cells without a record go first, in spec order
    slow = read_record_of(history, serial.cells[3])
    slow.update(status="timed out", time_limit=1e6, cell_seconds=None)
    (history / "cells" / serial.cells[3].name / "result.json").write_text(json.dumps(slow))
    (history / "cells" / serial.cells[0].name / "result.json").unlink()
    expected = expected_seconds(cells, history)
    assert cells[0].id not in expected and expected[cells[3].id] == 1e6
    rest = sorted(cells[1:3], key=lambda c: -expected[c.id])
    assert submission_order(cells, expected) == [cells[0], cells[3], *rest]
    assert expected_seconds(cells, tmp_path / "nothing") == {}


def read_record_of(sweep: Path, cell) -> dict:
    return json.loads((sweep / "cells" / cell.name / "result.json").read_text())
