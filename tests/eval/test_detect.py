"""``loopgraph detect``: the front end alone, scored against ground truth, on every kind of sequence."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import loopgraph
from loopgraph.eval.cli import main
from loopgraph.frontend.datasets.folder import write_dataset
from loopgraph.frontend.datasets.synthetic import SyntheticConfig, generate


@pytest.fixture(scope="module")
def synthetic_run(tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("detect") / "run"
    assert main(["detect", "synthetic", "--frames", "250", "--out", str(out), "--no-progress"]) == 0
    return out


def test_detect_writes_every_scored_candidate(synthetic_run: Path) -> None:
    names = {p.name for p in synthetic_run.iterdir()}
    assert names == {"detections.csv", "metrics.json", "pr.png", "config.toml"}
    rows = list(csv.DictReader((synthetic_run / "detections.csv").open()))
    assert list(rows[0]) == ["query", "match", "score", "rank", "accepted"]
    metrics = json.loads((synthetic_run / "metrics.json").read_text())
    assert len(rows) == metrics["candidates"] > 0
    # ranks restart at 1 for every query and scores fall along them
    by_query: dict[int, list[tuple[int, float]]] = {}
    for row in rows:
        by_query.setdefault(int(row["query"]), []).append((int(row["rank"]), float(row["score"])))
    for ranked in by_query.values():
        assert [r for r, _ in ranked] == list(range(1, len(ranked) + 1))
        assert all(a >= b for (_, a), (_, b) in zip(ranked, ranked[1:], strict=False))
    assert sum(int(r["accepted"]) for r in rows) == metrics["accepted"]


def test_detect_metrics_equal_the_library_scorer(synthetic_run: Path) -> None:
    from loopgraph.eval.loop_metrics import evaluate_loops, read_scores_csv

    metrics = json.loads((synthetic_run / "metrics.json").read_text())
    truth = generate(SyntheticConfig(frames=250)).loop_truth
    again = evaluate_loops(*read_scores_csv(synthetic_run / "detections.csv"), truth)
    assert metrics["recall_at_100_precision"] == pytest.approx(again.recall_at_full_precision, abs=1e-6)
    assert metrics["pr_auc"] == pytest.approx(again.auc, abs=1e-4)  # the CSV rounds scores to 1e-6
    assert 0.0 < metrics["recall_at_100_precision"] <= 1.0
    for key in ("ms_per_frame_mean", "ms_per_frame_p95", "ms_per_frame_max", "ms_per_frame_last10"):
        assert metrics[key] > 0
    assert metrics["ms_per_frame_mean"] <= metrics["ms_per_frame_max"]


def test_detect_reads_a_simulate_folder_without_odometry_use(tmp_path: Path) -> None:
    write_dataset(generate(SyntheticConfig(frames=120, seed=2)), tmp_path / "world")
    found = loopgraph.detect(tmp_path / "world", tolerance=2)
    assert found.metrics["frames"] == 120 and found.metrics["truth"] == "dataset"


def test_truth_file_and_pose_truth(tmp_path: Path) -> None:
    import dataclasses

    from loopgraph.eval.detect import DetectConfig, loop_truth_for

    sequence = generate(SyntheticConfig(frames=300))
    pairs = np.argwhere(sequence.loop_truth)
    assert len(pairs) > 0
    (tmp_path / "pairs.csv").write_text("query,match\n" + "".join(f"{q},{m}\n" for q, m in pairs))
    given, source = loop_truth_for(sequence, DetectConfig(truth=str(tmp_path / "pairs.csv")))
    assert source.endswith("pairs.csv")
    np.testing.assert_array_equal(given, sequence.loop_truth)
    # without a loop matrix, loops come from the ground-truth poses: the world's own rule
    bare = dataclasses.replace(sequence, loop_truth=None)
    derived, source = loop_truth_for(bare, DetectConfig(truth_radius=1.5, min_gap=40))
    assert source == "poses within 1.5 m"
    np.testing.assert_array_equal(derived, sequence.loop_truth)


def test_a_config_file_alone_repeats_a_detect_run(synthetic_run: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    args = ["detect", "--config", str(synthetic_run / "config.toml"), "--out", str(again), "--no-progress"]
    assert main(args) == 0
    assert (again / "detections.csv").read_bytes() == (synthetic_run / "detections.csv").read_bytes()
    assert (again / "config.toml").read_bytes() == (synthetic_run / "config.toml").read_bytes()


def test_bad_truth_file_is_one_line(tmp_path: Path, capsys) -> None:
    (tmp_path / "t.csv").write_text("query,match\n5,900\n")
    args = ["detect", "synthetic", "--frames", "60", "--truth", str(tmp_path / "t.csv")]
    args += ["--out", str(tmp_path / "o")]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "t.csv" in err and "\n" not in err
    assert not (tmp_path / "o").exists()


def test_lip6_outdoor_reproduces_the_measured_fs_figure(shared_data: Path, tmp_path: Path) -> None:
    # The protocol: Angeli truth, ±10 frames, matches more than 40 frames back.
    found = loopgraph.detect(shared_data / "lip6_outdoor", method="fs", tolerance=10, min_gap=40)
    assert found.metrics["frames"] == 1063
    assert found.metrics["queries_with_loops"] == 603
    assert found.metrics["recall_at_100_precision"] == pytest.approx(0.1177, abs=5e-4)  # measured 11.77 %
