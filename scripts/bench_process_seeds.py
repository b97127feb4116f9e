"""End-to-end runs of the synthetic world at several seeds: one JSON line of figures per run.

Each run is ``loopgraph.process("synthetic", config=...)`` with the default back end; the line has
the ATE before and after, loop precision and recall, the loops handed to the back end and how
many of them have a wrong relative pose against the reference (``eval.loop_metrics.wrong_pose``),
and the loops the back end kept with the place truth's false positives.

Usage::

    python scripts/bench_process_seeds.py --methods appearance sphere-tsidf appearance+fs --seeds 0 1 2
    python scripts/bench_process_seeds.py --methods laser-bayes fs --filter ds --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

import loopgraph
from loopgraph.eval.loop_metrics import loop_pose_errors, wrong_pose


def wrong_poses_to_backend(run) -> tuple[int, int]:
    """(hypotheses with a pose handed to the back end, how many have a wrong pose)."""
    posed = [h for h in run.hypotheses if h.T_match_query is not None]
    if not posed:
        return 0, 0
    pairs = np.array([(h.query, h.match) for h in posed], dtype=np.int64)
    errors = loop_pose_errors(pairs, np.array([h.T_match_query for h in posed]), np.asarray(run.ground_truth))
    return len(posed), int(wrong_pose(errors).sum())


def run_row(method: str, seed: int, loop_filter: str) -> dict:
    """The figures of one ``process`` run of ``method`` on the synthetic world at ``seed``."""
    tick = time.process_time()
    config = {"dataset": {"seed": seed}}
    if loop_filter != "none":
        config["filter"] = {"name": loop_filter}
    result = loopgraph.process("synthetic", method=method, config=config)
    m = result.metrics
    handed, wrong = wrong_poses_to_backend(result.run)
    return {
        "method": method, "filter": loop_filter, "seed": seed,
        "ate_odometry": round(m["ate_rmse_odometry"], 4), "ate": round(m["ate_rmse_optimized"], 4),
        "precision": m["loop_precision"], "recall": m["loop_recall"],
        "to_backend": handed, "to_backend_wrong_pose": wrong,
        "kept": m["loops_accepted"], "kept_false": m["loop_false_positives"],
        "cpu_seconds": round(time.process_time() - tick, 1),
    }  # fmt: skip


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", nargs="+", required=True, help="registered names or compositions (a+b)")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--filter", default="none", help='the [filter] stage: "none" or "ds"')
    args = parser.parse_args(argv)
    for seed in args.seeds:
        for method in args.methods:
            print(json.dumps(run_row(method, seed, args.filter)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
