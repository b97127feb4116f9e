"""Compositions run for real on Lip6 Outdoor, their fused hypotheses scored as bench_fusion.py scores them.

``bench_fusion.py`` replays cached member outputs; this runs each composition's members on the
frames (so a member's ``cameras`` rule applies) and scores every fused hypothesis by its fused
support (Angeli's truth, +-10 frames, matches more than 40 frames back).

Usage::

    OMP_NUM_THREADS=1 python scripts/bench_fusion_live.py appearance+fs appearance [--data DIR]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from loopgraph.backend.pipeline import run_frontend
from loopgraph.eval.detect import loop_truth_for
from loopgraph.eval.loop_metrics import evaluate_loops
from loopgraph.eval.run_config import RunConfig, resolve_method, with_overrides
from loopgraph.frontend.datasets import open_dataset
from loopgraph.frontend.datasets.data_root import data_root
from loopgraph.frontend.methods import make_method

TOLERANCE, MIN_GAP = 10, 40


def live_row(composition: str, source: Path) -> dict:
    """R@100P, AUC and CPU seconds of one composition run on ``source``."""
    options = {"truth": "angeli"}
    config = with_overrides(RunConfig(), dataset=source, method=composition, dataset_options=options)
    sequence = open_dataset(config.dataset)
    config = resolve_method(config, sequence.sensors)
    config = dataclasses.replace(
        config, detect=dataclasses.replace(config.detect, tolerance=TOLERANCE, min_gap=MIN_GAP)
    )
    truth, _ = loop_truth_for(sequence, config.detect)
    method = make_method(config.method.name, config.method.options)
    tick = time.process_time()
    run_frontend(sequence, method)
    cpu = time.process_time() - tick
    fused = [f.hypothesis for f in method.fused]
    queries = np.array([h.query for h in fused], dtype=np.int64)
    matches = np.array([h.match for h in fused], dtype=np.int64)
    scores = np.array([h.score for h in fused])
    summary = evaluate_loops(queries, matches, scores, truth, TOLERANCE, MIN_GAP).summary()
    return {"composition": composition, "r100": summary["recall_at_100_precision"], "auc": summary["auc"],
            "cpu_seconds": cpu}  # fmt: skip


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("compositions", nargs="+")
    parser.add_argument("--data", type=Path, default=None, help="data root (default: the configured one)")
    args = parser.parse_args(argv)
    source = (args.data or data_root()) / "lip6_outdoor"
    for composition in args.compositions:
        print(json.dumps(live_row(composition, source)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
