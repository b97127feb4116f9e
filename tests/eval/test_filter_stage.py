"""The [filter] table and the Dempster-Shafer filter stage between the method and the back end."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from loopgraph.backend.pipeline import run_pipeline
from loopgraph.eval import recording, recording_layout
from loopgraph.eval.outputs import LOOPS_HEADER, write_loops_csv
from loopgraph.eval.run_config import RunConfig, dumps_run_config, load_run_config, run_config_from_mapping
from loopgraph.frontend.config import ConfigError
from loopgraph.frontend.evidence.ds_filter import MASS_KEYS, DsFilterConfig
from loopgraph.frontend.geometry import se2
from loopgraph.frontend.types import Frame, LoopDetection, LoopHypothesis, Sequence


def test_filter_table_round_trips_and_default_writes_none(tmp_path: Path) -> None:
    assert "[filter]" not in dumps_run_config(RunConfig())
    config = run_config_from_mapping({"filter": {"name": "ds", "threshold": 0.8, "d_th": 15.0}})
    assert config.filter.options == DsFilterConfig(threshold=0.8, d_th=15.0)
    path = tmp_path / "config.toml"
    path.write_text(dumps_run_config(config))
    assert load_run_config(path) == config


@pytest.mark.parametrize(
    "table, message",
    [
        ({"name": "ds", "thresh": 0.5}, "filter.thresh"),
        ({"name": "none", "threshold": 0.5}, "filter.threshold"),
        ({"name": "bayes"}, "unknown filter 'bayes'"),
        ({"name": "ds", "threshold": 2.0}, "threshold"),
    ],
)
def test_bad_filter_tables_are_errors_naming_the_key(table, message) -> None:
    with pytest.raises(ConfigError, match=message):
        run_config_from_mapping({"filter": table})


class _FixedMethod:
    """A stand-in method that proposes fixed hypotheses in ``finish``."""

    name = "fixed"
    config = None

    def __init__(self, hypotheses):
        self._hypotheses = hypotheses

    def observe(self, frame):
        return LoopDetection(frame.index)

    def finish(self):
        return list(self._hypotheses)

    def reset(self):
        pass


def _circle_sequence(n: int = 120, period: int = 100) -> Sequence:
    """Frames driving a circle of ``period`` frames; odometry equals the truth."""
    frames = []
    for k in range(n):
        angle = 2 * np.pi * k / period
        pose = se2(10 * np.cos(angle), 10 * np.sin(angle), angle + np.pi / 2)
        frames.append(Frame(k, 0.5 * k, odometry=pose, ground_truth=pose))
    return Sequence("circle", frames, ("odometry", "ground_truth"))


def _loop(query: int, match: int, score: float) -> LoopHypothesis:
    return LoopHypothesis(query, match, score, "fixed", {}, se2(0.0, 0.0, 0.0), np.diag([11.0, 11.0, 400.0]))


def test_pipeline_filters_before_the_pose_graph_and_writes_masses(tmp_path: Path) -> None:
    revisit = [_loop(100 + k, k, 0.9) for k in range(10)]  # one lap later: same places
    isolated = [_loop(60, 5, 0.99)]  # looks alike, no neighbours, 19 m away by odometry
    method = _FixedMethod(revisit + isolated)
    plain = run_pipeline(_circle_sequence(), method)
    assert plain.proposed is None and plain.filtered is None and len(plain.graph.loops) == 11

    run = run_pipeline(_circle_sequence(), method, loop_filter=DsFilterConfig(d_th=10.0, threshold=0.9))
    assert len(run.proposed) == 11 and len(run.filtered.evidence) == 11
    assert [(c.j, c.i) for c in run.graph.loops] == [(h.query, h.match) for h in revisit]
    assert all(c.belief >= 0.9 for c in run.graph.loops)  # the support is the prior belief
    assert run.filtered.evidence[-1].support < 0.5

    path = tmp_path / "loops.csv"
    masses = {(h.query, h.match): h.evidence for h in run.hypotheses}
    write_loops_csv(path, run.graph, run.result, masses=masses)
    lines = path.read_text().splitlines()
    assert lines[0] == LOOPS_HEADER + "," + ",".join(MASS_KEYS)
    first = dict(zip(lines[0].split(","), lines[1].split(","), strict=True))
    assert float(first["ds_before_h"]) == pytest.approx(0.75 * 0.9, abs=1e-6)
    assert float(first["ds_support"]) == pytest.approx(float(first["score"]), abs=1e-6)
    write_loops_csv(path, plain.graph, plain.result)
    assert path.read_text().splitlines()[0] == LOOPS_HEADER


def test_the_recording_holds_every_hypothesis_masses_before_and_after_evidence(tmp_path: Path) -> None:
    revisit = [_loop(100 + k, k, 0.9) for k in range(10)]
    isolated = [_loop(60, 5, 0.99)]
    path = tmp_path / "run.rrd"
    recorder = recording.RerunRecorder(path)
    config = DsFilterConfig(d_th=10.0, threshold=0.9)
    run = run_pipeline(_circle_sequence(), _FixedMethod(revisit + isolated), observers=[recorder],
                       loop_filter=config)  # fmt: skip
    counts = recording.read_recording_summary(path)["counts"]
    # one row per hypothesis (11) plus the static series style; the threshold's two ends + style
    assert counts[recording_layout.EVIDENCE_BEFORE] == counts[recording_layout.EVIDENCE_AFTER] == 12
    assert counts[recording_layout.EVIDENCE_THRESHOLD] == 3
    after = recording.read_recording_values(path, recording_layout.EVIDENCE_AFTER, "Scalars:scalars")
    supports = sorted(e.support for e in run.filtered.evidence)
    assert sorted(v[0] for v in after if v) == pytest.approx(supports)
    before = recording.read_recording_values(path, recording_layout.EVIDENCE_BEFORE, "Scalars:scalars")
    assert sorted(v[0] for v in before if v) == pytest.approx(sorted([0.75 * 0.9] * 10 + [0.75 * 0.99]))
    (table,) = recording.read_recording_values(path, recording_layout.EVIDENCE_TABLE, "TextDocument:text")
    lines = table[0].splitlines()
    assert lines[0].startswith("| query | match | score | ds_before_h") and len(lines) == 2 + 11
    assert lines[2].startswith("| 60 | 5 |") and lines[2].endswith("| no |")  # the isolated one: query 60
    assert sum(line.endswith("| yes |") for line in lines) == 10
