"""End-to-end runs of the synthetic world at several seeds: one JSON line of figures per run.

Each run is ``loopgraph.process("synthetic", config=...)`` with the default back end; the line has
the ATE before and after, loop precision and recall, the loops handed to the back end and how
many of them have a wrong relative pose against the reference (``eval.loop_metrics.wrong_pose``),
and the loops the back end kept with the place truth's false positives.

Usage::

    python scripts/bench_process_seeds.py --methods appearance sphere-tsidf appearance+fs --seeds 0 1 2
    python scripts/bench_process_seeds.py --methods laser-bayes fs --filter ds --seeds 0 1 2
    python scripts/bench_process_seeds.py --methods fs --filter ds --filter-options '{"heading_drift": 0.05}'
    python scripts/bench_process_seeds.py --methods fs --method-options '{"min_score": 0.95}' --filter ds
"""

from __future__ import annotations

import argparse
import json
import time

import loopgraph
from loopgraph.eval.loop_metrics import wrong_pose_count


def run_row(
    method: str,
    seed: int,
    loop_filter: str,
    filter_options: dict | None = None,
    method_options: dict | None = None,
) -> dict:
    """The figures of one ``process`` run of ``method`` on the synthetic world at ``seed``.

    ``filter_options``: ``[filter]`` settings beside its name (e.g. ``{"heading_drift": 0.05}``);
    ``method_options``: ``[method]`` settings beside its name (e.g. ``{"min_score": 0.95}``).
    """
    tick = time.process_time()
    config = {"dataset": {"seed": seed}}
    if method_options:
        config["method"] = {"name": method, **method_options}
    if loop_filter != "none":
        config["filter"] = {"name": loop_filter, **(filter_options or {})}
    result = loopgraph.process("synthetic", method=method, config=config)
    m = result.metrics
    run = result.run
    handed = sum(h.T_match_query is not None for h in run.hypotheses)
    wrong = wrong_pose_count(run.hypotheses, run.ground_truth)
    truth = result.sequence.loop_truth
    place_false = None if truth is None else sum(not truth[h.query, h.match] for h in run.hypotheses)
    return {
        "method": method, "method_options": method_options or {}, "filter": loop_filter,
        "filter_options": filter_options or {}, "seed": seed,
        "ate_odometry": round(m["ate_rmse_odometry"], 4), "ate": round(m["ate_rmse_optimized"], 4),
        "precision": m["loop_precision"], "recall": m["loop_recall"],
        "to_backend": handed, "to_backend_wrong_pose": wrong, "to_backend_place_false": place_false,
        "kept": m["loops_accepted"], "kept_false": m["loop_false_positives"],
        "cpu_seconds": round(time.process_time() - tick, 1),
    }  # fmt: skip


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", nargs="+", required=True, help="registered names or compositions (a+b)")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--filter", default="none", help='the [filter] stage: "none" or "ds"')
    parser.add_argument("--filter-options", type=json.loads, default={}, help="[filter] settings (JSON)")
    parser.add_argument("--method-options", type=json.loads, default={}, help="[method] settings (JSON)")
    args = parser.parse_args(argv)
    for seed in args.seeds:
        for method in args.methods:
            row = run_row(method, seed, args.filter, args.filter_options, args.method_options)
            print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
