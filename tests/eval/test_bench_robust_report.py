"""The robust benchmark's summary: seeds averaged per outlier kind, timed-out cells counted apart."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from loopgraph.eval.benchmarking.robust_report import markdown, summary


def _cell(cells: Path, kind: str, seed: int, ate: float, precision: float, timed_out: bool = False) -> None:
    row = {"graph": "ring", "outliers": 100, "seed": seed, "option": "dcs", "kind": kind}
    if timed_out:
        row.update(timed_out=True, limit=60.0)
    else:
        row.update(ate=ate, precision=precision, recall=1.0, seconds=2.0 * (seed + 1), iterations=5)
    (cells / f"cell_ring_{kind}_100_{seed}_dcs.json").write_text(json.dumps(row))


def test_summary_separates_kinds_and_counts_timeouts(tmp_path) -> None:
    cells = tmp_path / "cells"
    cells.mkdir()
    (cells / "ring_clean.json").write_text(json.dumps({"ate": 2.0, "seconds": 0.1, "has_truth": True}))
    _cell(cells, "random", 0, ate=2.0, precision=1.0)
    _cell(cells, "random", 1, ate=4.0, precision=0.5)
    _cell(cells, "random", 2, ate=0.0, precision=0.0, timed_out=True)
    _cell(cells, "local", 0, ate=8.0, precision=0.25)
    table, clean = summary(cells)
    assert [r["kind"] for r in table] == ["random", "local"]  # OUTLIER_KINDS order
    random, local = table
    assert random["seeds"] == 2 and random["timed_out"] == 1
    assert random["ate_mean"] == pytest.approx(3.0) and random["ate_ratio"] == pytest.approx(1.5)
    assert random["precision"] == pytest.approx(0.75) and random["precision_min"] == 0.5
    assert random["seconds"] == pytest.approx(3.0)
    assert local["seeds"] == 1 and local["ate_ratio"] == pytest.approx(4.0) and local["timed_out"] == 0
    text = markdown(table, clean)
    assert "## random outliers: overview" in text and "## local outliers: every cell" in text
    assert "| dcs | 1.500 · 0.750 · 1.000 (1 t/o > 60 s) |" in text
    assert "| dcs | 4.000 · 0.250 · 1.000 |" in text


def test_a_cell_that_never_finished_is_listed(tmp_path) -> None:
    cells = tmp_path / "cells"
    cells.mkdir()
    _cell(cells, "random", 0, ate=0.0, precision=0.0, timed_out=True)
    table, clean = summary(cells)
    row = {"kind": "random", "graph": "ring", "option": "dcs", "outliers": 100}
    assert table == [{**row, "seeds": 0, "timed_out": 1, "limit": 60.0}]
    assert "| dcs | timed out (> 60 s) |" in markdown(table, clean)
