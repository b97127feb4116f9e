"""``loopgraph compare``: report.md and figures for hand-made runs; the worse-than-odometry warning."""

from __future__ import annotations

import json

import numpy as np

from loopgraph.eval.cli import main
from loopgraph.eval.report import write_report
from loopgraph.eval.trajectory_io import trajectory_from_se2, write_tum
from loopgraph.frontend.geometry import se2

N = 120


def _square(noise: float, seed: int) -> np.ndarray:
    """SE(2) poses (N, 3, 3) around a 10 m square loop, with a random-walk error."""
    t = np.linspace(0, 4, N, endpoint=False)
    side, frac = np.floor(t).astype(int), t % 1
    corners = np.array([[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]], float)
    xy = corners[side] + frac[:, None] * (corners[side + 1] - corners[side])
    yaw = side * np.pi / 2
    walk = np.cumsum(np.random.default_rng(seed).normal(scale=noise, size=(N, 3)), axis=0)
    return np.stack(
        [se2(x + dx, y + dy, a + da) for (x, y), a, (dx, dy, da) in zip(xy, yaw, walk, strict=True)]
    )


def _run(folder, optimized_noise: float, accepted: bool) -> None:
    folder.mkdir()
    stamps = np.arange(N, dtype=float)
    write_tum(folder / "trajectory_ground_truth.tum", trajectory_from_se2(stamps, _square(0.0, 0)))
    write_tum(folder / "trajectory_odometry.tum", trajectory_from_se2(stamps, _square(0.02, 1)))
    write_tum(folder / "trajectory_optimized.tum", trajectory_from_se2(stamps, _square(optimized_noise, 2)))
    rows = [f"{q},{q - 110},0.9,{int(accepted)},1.0,0.1,1" for q in range(112, 118)] + [
        "60,5,0.95,0,0.0,9.0,0"
    ]
    (folder / "loops.csv").write_text(
        "query,match,score,accepted,weight,residual,correct\n" + "\n".join(rows) + "\n"
    )
    (folder / "metrics.json").write_text(json.dumps({"frames": N}))


def test_two_runs_report_and_worse_warning(tmp_path, capsys):
    _run(tmp_path / "closed", 0.002, True)
    _run(tmp_path / "worse", 0.08, True)  # "optimised" far noisier than odometry
    out = tmp_path / "report"
    assert main(["compare", str(tmp_path / "closed"), str(tmp_path / "worse"), "--out", str(out)]) == 0
    assert "WARNING" in capsys.readouterr().err
    text = (out / "report.md").read_text()
    assert "`closed`" in text and "`worse`" in text and "| ATE RMSE optimized [m] |" in text
    assert "optimis" not in text  # one spelling, as the file names
    assert "worse than odometry" in text and "run `worse` worse" in text.replace("made run", "run")
    assert "run `closed` worse" not in text.replace("made run", "run")
    for name in ("closed", "worse"):
        for fig in ("trajectories", "error", "drift", "pr"):
            png = out / f"{name}_{fig}.png"
            assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", png
            assert f"({name}_{fig}.png)" in text
    assert "Drift at each accepted revisit" in text


def test_reference_option_and_leave_one_out_skipped_without_graph(tmp_path):
    _run(tmp_path / "a", 0.002, False)
    ref = tmp_path / "gt.tum"
    (tmp_path / "a" / "trajectory_ground_truth.tum").rename(ref)
    path, reports = write_report([tmp_path / "a"], tmp_path / "r", reference=ref)
    assert reports[0].loo == [] and not reports[0].worse_than_odometry
    assert reports[0].summary["loops_accepted"] == 0
    _, no_ref = write_report([tmp_path / "a"], tmp_path / "r2")
    assert "ate_rmse_optimized" not in no_ref[0].summary
    assert "no reference trajectory" in (tmp_path / "r2" / "report.md").read_text()


def test_recording_holds_similarity_diagnostics_and_scored_labels(tmp_path):
    """The .rrd read back: similarity image values, per-method diagnostics, weight / score labels."""
    from rerun.chunk import RrdReader

    from loopgraph.backend.pose_graph import OptimizationResult, build_pose_graph
    from loopgraph.eval import recording, recording_layout
    from loopgraph.frontend.geometry import relative
    from loopgraph.frontend.types import Frame, LoopDetection, LoopHypothesis, Sequence

    n = 8
    odo = np.stack([se2(float(k), 0.0, 0.0) for k in range(n)])
    frames = [Frame(k, 0.1 * k, odometry=odo[k]) for k in range(n)]
    path = tmp_path / "run.rrd"
    rec = recording.RerunRecorder(path)
    rec.on_start(Sequence("s", frames), {})
    hyp = LoopHypothesis(7, 1, 0.8, "m", T_match_query=relative(odo[1], odo[7]), information=np.eye(3))
    for f in frames:
        rec.on_frame(f, f.odometry)
        if f.index >= 6:
            cands = (
                (hyp, LoopHypothesis(7, 2, 0.4, "m")) if f.index == 7 else (LoopHypothesis(6, 0, 0.2, "m"),)
            )
            acc = (hyp,) if f.index == 7 else ()
            rec.on_detection(
                LoopDetection(
                    f.index,
                    cands,
                    acc,
                    {"belief_mass": 0.25 * f.index - 1.0, "flag": True, "words": 100.0 * f.index},
                )
            )
    graph = build_pose_graph(odo, np.array([0.1, 0.1, 0.01]), [hyp], np.array([f.stamp for f in frames]))
    rec.on_optimized(
        graph, OptimizationResult(odo, np.array([0.9]), np.array([True]), np.array([0.1]), 1, 1.0, 0.5, 0.0)
    )
    rec.on_finished({})
    summary = recording.read_recording_summary(path)
    # masses in [0, 1] and counts in the hundreds get a plot each
    assert summary["counts"][f"{recording_layout.DIAGNOSTIC_SCORES}/belief_mass"] == 2
    assert summary["counts"][f"{recording_layout.DIAGNOSTIC_MAGNITUDES}/words"] == 2
    assert not any(name.endswith("/flag") for name in summary["entities"])
    values, labels, image = [], [], None
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        name = chunk.entity_path.lstrip("/")
        if name == f"{recording_layout.DIAGNOSTIC_SCORES}/belief_mass":
            values += [v[0] for v in batch.column("Scalars:scalars").to_pylist()]
        if name == recording_layout.LOOPS_ACCEPTED and "LineStrips2D:labels" in batch.schema.names:
            labels += batch.column("LineStrips2D:labels").to_pylist()[0]
        if name == recording_layout.SIMILARITY and "Image:buffer" in batch.schema.names:
            image = np.array(batch.column("Image:buffer").to_pylist()[0][0], dtype=np.uint8).reshape(n, n)
    assert sorted(values) == [0.5, 0.75]
    assert labels == ["1-7 w=0.90 s=0.80"]
    expected = np.zeros((n, n), np.uint8)
    expected[7, 1], expected[7, 2], expected[6, 0] = 204, 102, 51
    np.testing.assert_array_equal(image, expected)


def test_leave_one_out_measures_what_the_closing_loop_bought(tmp_path):
    from loopgraph.backend.g2o import write_g2o
    from loopgraph.backend.pose_graph import build_pose_graph
    from loopgraph.eval.report import leave_one_out, load_run
    from loopgraph.frontend.datasets.odometry_noise import OdometryNoise, reference_plus_noise
    from loopgraph.frontend.geometry import relative
    from loopgraph.frontend.types import LoopHypothesis

    folder = tmp_path / "run"
    _run(folder, 0.002, True)
    truth = _square(0.0, 0)
    # Integrated odometry that drifts (heading bias), so closing the square really helps.
    odometry = reference_plus_noise(truth, OdometryNoise(heading_bias=0.02, scale_bias=0.0), seed=3)
    stamps = np.arange(N, dtype=float)
    write_tum(folder / "trajectory_odometry.tum", trajectory_from_se2(stamps, odometry))
    info = np.diag([100.0, 100.0, 400.0])
    closing = [
        LoopHypothesis(q, q - 110, 0.9, "test", {}, relative(truth[q - 110], truth[q]), info)
        for q in range(112, 118)
    ]
    wrong = LoopHypothesis(60, 5, 0.95, "test", {}, se2(0.0, 0.0, 0.0), info)  # 12 m apart
    graph = build_pose_graph(odometry, np.array([0.02, 0.02, 0.01]), [*closing, wrong])
    write_g2o(graph, folder / "graph.g2o")
    loops = folder / "loops.csv"
    loops.write_text(loops.read_text().replace("60,5,0.95,0,0.0,9.0,0", "60,5,0.95,1,0.5,9.0,0"))
    rows = {(row["query"], row["match"]): row for row in leave_one_out(load_run(folder))}
    assert len(rows) == 7
    # The wrong loop is the one whose removal helps most, and by a lot.
    assert max(rows, key=lambda k: rows[k]["change"]) == (60, 5)
    assert rows[(60, 5)]["change"] > 0.5 and rows[(60, 5)]["ate_without"] < 0.5
    assert all(r["change"] == r["ate_with"] - r["ate_without"] for r in rows.values())
    assert rows[(60, 5)]["weight"] == 0.5
