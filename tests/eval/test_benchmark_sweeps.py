"""The robust and loop benchmarks as sweeps: the scripts' flags mapped onto their specs, iSAM2 cells."""

from __future__ import annotations

import importlib.util
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from loopgraph.eval.config_io import dumps_toml, read_toml
from loopgraph.eval.sweep import expand_cells, read_spec, run_sweep
from loopgraph.eval.sweep.benchmark_reports import loop_rows
from loopgraph.eval.sweep.spec import with_changes, write_spec

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


def _script(name: str):
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def square(tmp_path_factory) -> Path:
    """A 100-node square-route pose graph (no truth: scored against its clean solve)."""
    from loopgraph.backend.g2o import write_g2o
    from tests.backend.test_robust import scenario

    folder = tmp_path_factory.mktemp("square")
    write_g2o(scenario(0, planted=()).graph, folder / "square.g2o")
    return folder / "square.g2o"


def test_spec_files_round_trip_with_dotted_keys_and_dataset_tables(tmp_path):
    tables = read_toml(SCRIPTS / "sweeps" / "loops.toml")
    assert tomllib.loads(dumps_toml(tables)) == tables
    changed = with_changes(tables, {("sweep", "grid", "detect.tolerance"): [0, 5], ("sweep", "seeds"): None})
    assert changed["sweep"]["grid"] == {"detect.tolerance": [0, 5]} and "seeds" not in changed["sweep"]
    assert "grid" not in tables["sweep"]  # a copy: the base is left as it was
    spec = write_spec(changed, tmp_path / "s.toml", header="made here")
    assert (tmp_path / "s.toml").read_text().startswith("# made here\n")
    assert spec.grid == (("detect.tolerance", (0, 5)),) and len(spec.datasets) == 5


def test_the_robust_spec_is_the_scripts_grid_and_the_flags_choose_its_values(tmp_path):
    from loopgraph.backend.config import ROBUST_OPTIONS
    from loopgraph.backend.graph_datasets import BENCHMARK_GRAPHS

    bench = _script("bench_robust")
    base = read_toml(bench.SPEC)
    spec = read_spec(bench.SPEC)  # the defaults the script had: every graph and option
    assert [d.name for d in spec.datasets] == list(BENCHMARK_GRAPHS) and spec.methods == ROBUST_OPTIONS
    assert spec.grid == (("outliers.count", (0, 10, 100, 500, 1000)),) and spec.seeds == (0, 1, 2)
    assert spec.time_limit == 900 and spec.report == "robust" and spec.shared["outliers"]["kind"] == "random"
    assert bench.robust_tables(base) == base
    tables = bench.robust_tables(base, graphs=["ring", "manhattan-edges"], levels=[0, 100], seeds=[4, 5],
                                 options=["dcs", "pcm+gnc"], kind="grouped", time_limit=60)  # fmt: skip
    cells = expand_cells(write_spec(tables, tmp_path / "r.toml"))
    # the outlier-free level once per graph and option, the other level once per seed
    axes = [(c.axes["dataset"], c.axes["method"], c.axes["outliers.count"], c.axes["seed"]) for c in cells]
    assert axes == [
        (g, o, n, s) for g in ("ring", "manhattan-edges") for o in ("dcs", "pcm+gnc")
        for n, s in ((0, 4), (100, 4), (100, 5))
    ]  # fmt: skip
    assert {c.job["outliers"]["kind"] for c in cells} == {"grouped"}
    assert {(c.job["backend"]["robust"], c.job["backend"]["rejection"]) for c in cells} == {
        ("dcs", "none"), ("gnc", "pcm")
    }  # fmt: skip
    assert read_spec(tmp_path / "r.toml").time_limit == 60
    # --isam-kernels: the same axes solved with iSAM2; --isam: city10000's batch and iSAM2 twins
    incremental = expand_cells(write_spec(bench.robust_tables(base, graphs=["ring"], levels=[0], seeds=[0],
                                                              options=["cauchy"], incremental=True),
                                          tmp_path / "i.toml"))  # fmt: skip
    assert [c.job["backend"]["incremental"] for c in incremental] == [True]
    twins = expand_cells(write_spec(bench.isam_tables(base), tmp_path / "t.toml"))
    assert [(c.job["graph"]["name"], c.job["backend"]["robust"], c.job["backend"]["incremental"])
            for c in twins] == [("city10000", "staged", False), ("city10000", "staged", True)]  # fmt: skip


def test_the_loop_spec_is_the_scripts_grid_and_the_flags_choose_its_values(tmp_path):
    from loopgraph.eval.benchmarking.loop_report import DATASETS

    bench = _script("bench_loops")
    base = read_toml(bench.SPEC)
    spec = read_spec(bench.SPEC)
    assert spec.methods == ("fs", "laser-bayes") and spec.report == "loops"
    # each entry is the protocol the page describes (loop_report.DATASETS)
    for entry in spec.datasets:
        source, options, tolerance, min_gap = DATASETS[entry.name]
        settings = dict(entry.settings)
        assert entry.source == ("synthetic" if source == "synthetic" else "{data}/" + source)
        assert {
            k.removeprefix("dataset."): v for k, v in settings.items() if k.startswith("dataset.")
        } == options
        assert (settings.get("detect.tolerance", 0), settings["detect.min_gap"]) == (tolerance, min_gap)
    assert [d.name for d in spec.datasets] == list(DATASETS)
    assert bench.loop_tables(base) == base
    chosen = read_spec(
        _spec_file(tmp_path, bench.loop_tables(base, methods=["gist"], datasets=["synthetic-2"]))
    )
    assert chosen.methods == ("gist",) and [d.name for d in chosen.datasets] == ["synthetic-2"]
    with pytest.raises(ValueError, match="unknown dataset.*synthetic-9"):
        bench.loop_tables(base, datasets=["synthetic-9"])


def _spec_file(folder: Path, tables: dict) -> Path:
    path = folder / "spec.toml"
    path.write_text(dumps_toml(tables))
    return path


def test_a_method_without_the_sensor_it_needs_reads_n_a():
    def record(method, dataset, error):
        return {
            "axes": {"method": method, "dataset": dataset},
            "status": "failed",
            "error": error,
            "metrics": {},
        }

    needs = "ValueError: method laser-bayes needs a laser scan, frame 0 has none"
    records = [
        record("laser-bayes", "lip6-angeli", needs),
        record("laser-bayes", "lip6-angeli", "disk full"),
        record("fs", "lip6-angeli", needs),
    ]
    rows = loop_rows(records)
    assert [r["status"] for r in rows] == ["n/a (needs scan)", "failed: disk full", f"failed: {needs}"]


def test_incremental_cells_time_each_node_and_sit_beside_their_batch_twins(square, tmp_path):
    """``"backend.incremental" = [false, true]``: iSAM2 figures, and the report's iSAM2 sections."""
    from loopgraph.backend.config import BackendConfig
    from loopgraph.backend.graph_datasets import read_pose_graph
    from loopgraph.backend.gtsam_adapter import optimize
    from loopgraph.backend.solve import solve, solve_incremental
    from loopgraph.eval.benchmarking.robust_cells import precision_recall
    from loopgraph.eval.benchmarking.wrong_loops import add_outliers
    from loopgraph.eval.metrics import ate_rmse

    text = (
        f'[sweep]\nkind = "optimize"\ndatasets = ["{square}"]\nmethods = ["cauchy"]\nseeds = [1]\n'
        'report = "robust"\n[sweep.grid]\n"outliers.count" = [6]\n"backend.incremental" = [false, true]\n'
    )
    (tmp_path / "spec.toml").write_text(text)
    result = run_sweep(read_spec(tmp_path / "spec.toml"), tmp_path / "out", serial=True)
    batch, isam = result.records
    assert [r["status"] for r in result.records] == ["ok", "ok"]
    graph, is_outlier = add_outliers(read_pose_graph(square), 6, "random", 1)
    reference = optimize(read_pose_graph(square), "none").poses
    solved, steps = solve_incremental(graph, BackendConfig(robust="cauchy", incremental=True))
    m = isam["metrics"]
    assert m["ate"] == pytest.approx(ate_rmse(solved.poses, reference), rel=1e-9, abs=1e-12)
    assert (m["precision"], m["recall"]) == precision_recall(solved.loop_accepted, is_outlier)
    assert 0 < m["step_median_ms"] <= m["step_max_ms"] and m["steps_seconds"] <= m["seconds"]
    assert len(steps) == m["nodes"] == len(graph)
    assert "step_median_ms" not in batch["metrics"]
    cells = tmp_path / "out" / "robust" / "cells"
    row = json.loads((cells / "isam_square_random_6_1_cauchy.json").read_text())
    twin = json.loads((cells / "cell_square_random_6_1_cauchy.json").read_text())
    assert (row["ate"], twin["ate"]) == (m["ate"], batch["metrics"]["ate"])
    plain = solve(graph, BackendConfig(robust="cauchy"))
    gap = np.linalg.norm(solved.poses[:, :2, 2] - plain.poses[:, :2, 2], axis=1).max()
    assert row["position_gap_max_m"] == pytest.approx(gap, rel=1e-6, abs=1e-9)  # g2o's printed digits
    page = (tmp_path / "out" / "robust" / "bench_robust.md").read_text()
    assert "## iSAM2 with each kernel" in page and "## iSAM2 against batch" in page
    line = next(
        x for x in page.splitlines() if x.startswith("| square | random | 6 | 1 | cauchy | ") and " m |" in x
    )
    assert f"| {twin['ate']:.4f} | {row['ate']:.4f} | {abs(row['ate'] - twin['ate']):.4f} m |" in line


def test_the_robust_script_runs_its_grid_as_a_sweep(square, tmp_path, capsys):
    bench = _script("bench_robust")
    spec = tmp_path / "grid.toml"
    base = with_changes(read_toml(bench.SPEC), {("sweep", "datasets"): [str(square)]})
    del base["sweep"]["time_limit"]  # no child process per cell: a fast test
    spec.write_text(dumps_toml(base))
    out = tmp_path / "out"
    flags = ["--out", str(out), "--spec", str(spec), "--serial", "--no-progress", "--levels", "0", "6"]
    assert bench.main([*flags, "--seeds", "1", "2", "--options", "dcs"]) == 0
    assert bench.main([*flags, "--seeds", "1", "--isam-kernels", "dcs"]) == 0
    written = read_spec(out / "bench_robust.toml")  # the last spec run, as loopgraph sweep reads it
    assert written.methods == ("dcs",) and written.shared["backend"] == {"incremental": True}
    names = ["cell_0_0", "cell_6_1", "cell_6_2", "isam_0_0", "isam_6_1"]
    assert sorted(p.name for p in (out / "robust" / "cells").glob("*_dcs.json")) == [
        n.replace("_", "_square_random_", 1) + "_dcs.json" for n in names
    ]
    page = (out / "robust" / "bench_robust.md").read_text()
    assert "| square | dcs | 6 | 2 |" in page and "## iSAM2 against batch" in page
    capsys.readouterr()
    assert bench.main(["--out", str(out), "--worst", "dcs"]) == 0
    assert "| square | random | 6 | 2 |" in capsys.readouterr().out
    assert bench.main([*flags, "--seeds", "1", "--options", "dcs", "--workers", "2"]) == 2
    assert "--serial runs in this process" in capsys.readouterr().err
