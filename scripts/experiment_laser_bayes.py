"""Method ``laser-bayes`` on the CARMEN logs and the synthetic world: ATE, loops, lambda sensitivity.

Runs the whole pipeline (method -> pose graph -> GNC) per case and writes a markdown report and
the raw rows as JSON. Cases: the three logs with ``reference+noise`` odometry over 5 noise seeds,
the logs with ``log-increments`` odometry, a lambda sweep on every log (seed 0) and the
synthetic world's 361-beam scans. Besides the loop precision against pose-derived truth
(``frontend.datasets.carmen_sequence.with_loop_truth``), each accepted loop's ICP pose is compared with
the reference relative pose: a loop whose pose is off by more than 0.5 m or 0.1 rad is counted
as *wrong* whatever the truth matrix says.

Usage::

    PYTHONPATH=. python scripts/experiment_laser_bayes.py --out results/laser_bayes [--jobs 2] [--quick]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from loopgraph.frontend.datasets.data_root import data_root

DATA = data_root()

LOGS = ("intel", "aces", "csail")
LAMBDAS = (5, 20, 40, 80, 150)


def run_case(case: dict) -> dict:
    """One pipeline run; returns the case with its metrics.

    ``case`` holds ``log``, ``odometry``, ``seed``, optionally ``method`` (laser-bayes overrides)
    and ``backend`` (``BackendConfig`` fields; the default back end when absent).
    """
    logging.disable(logging.WARNING)
    from loopgraph.backend.pipeline import BackendConfig, run_pipeline
    from loopgraph.eval.loop_metrics import loop_pose_errors, wrong_pose
    from loopgraph.eval.outputs import run_metrics
    from loopgraph.frontend.datasets import load_sequence
    from loopgraph.frontend.methods import make_method

    if case["log"] == "synthetic":
        sequence, _ = load_sequence("synthetic", {"seed": case["seed"]})
    else:
        options = {"odometry": case["odometry"], "seed": case["seed"]}
        sequence, _ = load_sequence(DATA / "carmen" / f"{case['log']}-corrected.log.gz", options)
    method = make_method("laser-bayes", case.get("method", {}))
    run = run_pipeline(sequence, method, BackendConfig(**case.get("backend", {})))
    metrics = run_metrics(sequence, run)
    observe = np.asarray(method.timing["observe"])
    rebuild = np.asarray(method.timing["pca_rebuild"])
    # the front end's own loops scored by their pose, before the back end decides
    proposed = [h for h in run.hypotheses if h.T_match_query is not None]
    pairs = np.asarray([(h.query, h.match) for h in proposed], dtype=int).reshape(-1, 2)
    poses = np.asarray([h.T_match_query for h in proposed]).reshape(-1, 3, 3)
    reference = np.asarray([f.ground_truth for f in sequence.frames])
    frontend_wrong = int(wrong_pose(loop_pose_errors(pairs, poses, reference)).sum())
    return {
        **case,
        **{
            k: metrics.get(k)
            for k in (
                "ate_rmse_odometry",
                "ate_rmse_optimized",
                "ate_ratio",
                "loops_proposed",
                "loops_accepted",
                "loop_precision",
                "loop_recall",
                "loop_pose_precision",
                "frames",
            )
        },
        "wrong_pose_loops": metrics["loop_wrong_pose"],
        "frontend_wrong_pose_loops": frontend_wrong,
        "ms_per_scan": 1000 * float(observe.mean()),
        "cpu_ms_per_scan": 1000 * float(np.mean(method.timing["observe_cpu"])),
        "ms_pca_rebuild": 1000 * float(rebuild.mean()),
        "submaps": int(method.submap_labels[-1] + 1),
        "nodes": int(method.node_labels[-1] + 1),
    }


def cases(quick: bool) -> list[dict]:
    """Every case of the report: noise seeds, log increments, the synthetic world, then the lambda sweep."""
    seeds = (0,) if quick else range(5)
    noise = "reference+noise"
    out = [{"group": "noise", "log": log, "odometry": noise, "seed": s} for log in LOGS for s in seeds]
    out += [{"group": "increments", "log": log, "odometry": "log-increments", "seed": 0} for log in LOGS]
    out += [{"group": "synthetic", "log": "synthetic", "odometry": "synthetic", "seed": 0}]
    # the synthetic world's twin places are exact copies: only a tighter odometry gate separates them
    linear_gate = {"odometry_sigma_xy_quadratic": 0.0}
    synthetic = {"group": "synthetic", "log": "synthetic", "odometry": "synthetic", "seed": 0}
    out += [{**synthetic, "method": linear_gate}]
    lambdas = (20,) if quick else LAMBDAS
    out += [
        {"group": "lambda", "log": "intel", "odometry": noise, "seed": 0, "method": {"dimension": d}}
        for d in lambdas
        if d != 40
    ]
    return out


def _fmt(x, digits=3) -> str:
    return "n/a" if x is None else (f"{x:.{digits}f}" if isinstance(x, float) else str(x))


def report(rows: list[dict]) -> str:
    """Markdown tables of the rows."""
    cols = (
        "log",
        "odometry",
        "seed",
        "ate_rmse_odometry",
        "ate_rmse_optimized",
        "ate_ratio",
        "loops_proposed",
        "loops_accepted",
        "wrong_pose_loops",
        "loop_precision",
        "loop_recall",
        "submaps",
        "nodes",
        "ms_per_scan",
        "ms_pca_rebuild",
    )
    lines = [
        "# laser-bayes experiments",
        "",
        "Loop truth: reference positions within 3.0 m, at least 50 scans apart.",
        "",
        "| " + " | ".join(cols) + " |",
        "|" + "---|" * len(cols),
    ]
    runs = [r for r in rows if r["group"] != "lambda"]
    for r in runs:
        lines.append("| " + " | ".join(_fmt(r.get(c)) for c in cols) + " |")
    lines += [
        "",
        "## reference+noise over seeds (mean / worst)",
        "",
        "| log | ATE odo mean | ATE opt mean | ratio mean | ratio worst | loops accepted mean | "
        "wrong loops total | precision worst | recall mean |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for log in LOGS:
        g = [r for r in rows if r["group"] == "noise" and r["log"] == log]
        if not g:
            continue
        prec = [r["loop_precision"] for r in g if r["loops_accepted"]]
        lines.append(
            f"| {log} | {np.mean([r['ate_rmse_odometry'] for r in g]):.3f} | "
            f"{np.mean([r['ate_rmse_optimized'] for r in g]):.3f} | "
            f"{np.mean([r['ate_ratio'] for r in g]):.3f} | "
            f"{max(r['ate_ratio'] for r in g):.3f} | {np.mean([r['loops_accepted'] for r in g]):.1f} | "
            f"{sum(r['wrong_pose_loops'] for r in g)} | {_fmt(min(prec) if prec else None)} | "
            f"{np.mean([r['loop_recall'] for r in g]):.3f} |"
        )
    lines += [
        "",
        "## lambda sensitivity (reference+noise, seed 0): ATE ratio / loops accepted / wrong",
        "",
        "| log | " + " | ".join(f"lambda={d}" for d in LAMBDAS) + " |",
        "|---|" + "---|" * len(LAMBDAS),
    ]
    for log in LOGS:
        cells = []
        for d in LAMBDAS:
            match = [
                r
                for r in rows
                if r["log"] == log
                and r["seed"] == 0
                and r["odometry"] == "reference+noise"
                and r.get("method", {}).get("dimension", 40) == d
            ]
            cells.append(
                "-"
                if not match
                else f"{match[0]['ate_ratio']:.3f} / {match[0]['loops_accepted']} / "
                f"{match[0]['wrong_pose_loops']}"
            )
        lines.append(f"| {log} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Run every case and write ``report.md`` and ``rows.json`` into ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--quick", action="store_true", help="seed 0 only, one extra lambda")
    parser.add_argument("--groups", nargs="*", default=None, help="only these groups (noise, lambda, ...)")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    selected = [c for c in cases(args.quick) if args.groups is None or c["group"] in args.groups]
    rows = []
    with ProcessPoolExecutor(args.jobs) as pool:
        for row in pool.map(run_case, selected):
            rows.append(row)
            print(json.dumps(row), flush=True)
            (args.out / "rows.json").write_text(json.dumps(rows, indent=1))
            (args.out / "report.md").write_text(report(rows))
    print(report(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
