"""The odometry heading bias in ``process``: on or off, and its prior, chosen leave one out.

The structure of ``scripts/bench_odometry_noise.py``, whose functions it reuses: each front end
runs ONCE per case (``run_frontend_cell``, pickled under ``CACHE/frontend/CASE.pkl``), then only
the back end is re-solved (``solve_cell``: ``backend.pipeline.build_and_solve``, the call
``process`` makes) for every variant of ``variants``, with ``staged``, and with ``gnc`` for
today's default and every variant a fold chooses; rows are cached in ``CACHE/rows.json`` (keys
distinct from that script's), so the command resumes.

Selection: ``bench_odometry_noise.choose`` against today's default (``heading_bias = false``):
five groups (the four CARMEN logs with ``laser-bayes`` and ``reference+noise`` seed 0, and the
synthetic world, default method and ``fs``, seeds 0-2); a variant is feasible on the tuning
groups if no case loses loop precision, no CARMEN log keeps more wrong-pose loops and the
synthetic world's mean ATE ratio (per method) is not above today's; among the feasible, the
smallest mean over groups of the mean ``staged`` ATE ratio. Intel seeds 1-2, and ``EXTRA``
(Freiburg 079, CSAIL and ACES seeds 1-2, the synthetic world's default method seeds 3-5) are
reported outside the rule.

Usage::

    OMP_NUM_THREADS=1 nice -n 5 python scripts/bench_heading_bias.py --cache DIR [--table FILE.md]
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_odometry_noise import (  # noqa: E402
    CASES,
    _carmen,
    _synthetic,
    fold_choices,
    load_rows,
    report,
    row_key,
    run_frontend_cell,
    solve_rows,
    write_table,
)

TODAY = "heading bias off (today)"
EXTRA = [
    *(_carmen(log, s) for log in ("freiburg-079", "csail", "aces") for s in (1, 2)),
    *({**_synthetic(None, s), "group": "extra"} for s in (3, 4, 5)),
]
"""More seeds, reported outside the rule (group ``extra``), as Intel's seeds 1-2 are."""
PRIORS = (0.001, 0.003, 0.01, 0.03, 0.1)
"""Standard deviations of the bias's prior [rad/m] (``heading_bias_prior``)."""
WALKS = {"x1": (0.01, 0.005, 0.02, 0.002), "x3": (0.03, 0.015, 0.06, 0.006)}
"""The estimate's heading random walk (``heading_bias_alphas``): the calibrated motion model (x1
of ``bench_odometry_noise``'s grid) or the one the back end states (x3, ``odometry_alphas``)."""


SHOWN = ("heading bias, prior 0.01 rad/m, walk x1",)
"""Variants the summary table shows besides those a fold chooses."""


def variants() -> dict[str, dict]:
    """Name -> ``BackendConfig`` fields: today's default, and the bias estimated with each prior
    and random walk."""
    out = {TODAY: {}}
    for walk, alphas in WALKS.items():
        for prior in PRIORS:
            name = f"heading bias, prior {prior:g} rad/m, walk {walk}"
            out[name] = {"heading_bias": True, "heading_bias_prior": prior, "heading_bias_alphas": alphas}
    return out


def _estimate_seconds(cell: dict, fields: dict) -> float:
    """Wall time of the bias estimate and correction alone (``debiased_odometry``) [s]."""
    from loopgraph.backend.config import BackendConfig
    from loopgraph.backend.heading_bias import debiased_odometry
    from loopgraph.backend.pose_graph import loop_constraints
    from loopgraph.frontend.types import LoopHypothesis

    loops = tuple(loop_constraints(LoopHypothesis(**h) for h in cell["hypotheses"]))
    tick = time.perf_counter()
    debiased_odometry(cell["odometry"], loops, BackendConfig(**fields))
    return time.perf_counter() - tick


def _summary(row: dict) -> str:
    precision = "-" if row["loop_precision"] is None else f"{row['loop_precision']:.3f}"
    recall = "-" if row["loop_recall"] is None else f"{row['loop_recall']:.3f}"
    return (f"{row['ate_ratio']:.4f} / {row['ate_rmse_optimized']:.4f} m, {row['loops_accepted']}/"
            f"{row['loops_proposed']}, {row['loop_wrong_pose']} wrong, P {precision} R {recall}")  # fmt: skip


def summary_table(cases: list[dict], rows: dict, names: list[str]) -> str:
    """Markdown: every case with today's default and ``names`` (staged), and ``gnc`` today."""
    header = ["case", f"staged, {TODAY}", *(f"staged, {n}" for n in names), f"gnc, {TODAY}"]
    lines = [
        "Cell: ATE ratio / ATE, loops kept / proposed, kept loops with a wrong pose, loop precision "
        "and recall (3 m truth for the CARMEN logs, frame truth for the synthetic world).",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
    ]
    for c in cases:
        cells = [_summary(rows[row_key(c["name"], n, "staged")]) for n in (TODAY, *names)]
        cells.append(_summary(rows[row_key(c["name"], TODAY, "gnc")]))
        lines.append(f"| {c['name']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def ratio_grid(cases: list[dict], rows: dict, names: list[str]) -> str:
    """Markdown: the staged ATE ratio and kept wrong-pose loops of every variant on every case."""
    short = [c["name"].replace("synthetic-", "syn-").replace("default-", "") for c in cases]
    lines = [
        "Cell: staged ATE ratio / kept loops with a wrong pose.",
        "",
        "| variant | " + " | ".join(short) + " |",
        "|" + "---|" * (len(cases) + 1),
    ]
    for n in names:
        cells = [rows[row_key(c["name"], n, "staged")] for c in cases]
        lines.append(
            f"| {n} | " + " | ".join(f"{r['ate_ratio']:.4f} / {r['loop_wrong_pose']}" for r in cells) + " |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cache", type=Path, required=True, help="cache folder (outside the repo)")
    parser.add_argument("--table", type=Path, default=None, help="write the markdown table here")
    parser.add_argument("--frontend-only", action="store_true", help="only run and cache the front ends")
    args = parser.parse_args(argv)
    logging.disable(logging.WARNING)
    cases = [*CASES, *EXTRA]
    cells = {c["name"]: run_frontend_cell(c, args.cache) for c in cases}
    if args.frontend_only:
        return 0
    grid = variants()
    names = list(grid)
    rows = load_rows(args.cache)
    solve_rows(cells, names, "staged", args.cache, rows, grid)
    _, chosen = fold_choices(rows, cases, names, TODAY)
    solve_rows(cells, [TODAY, *sorted(chosen)], "gnc", args.cache, rows, grid)
    table = report(cases, rows, names, TODAY).split("\n| variant | score |")[0]  # its wide grid: ratio_grid
    table += "\n" + ratio_grid(cases, rows, names)
    shown = sorted(chosen - {TODAY}) + [n for n in SHOWN if n not in chosen]
    table += "\n" + summary_table(cases, rows, shown)
    seconds = {n: _estimate_seconds(cells["freiburg-079-s0"], grid[n]) for n in names if n != TODAY}
    table += "\nThe estimate and correction alone on freiburg-079-s0 (4791 poses): " + ", ".join(
        f"{n}: {s * 1000:.0f} ms" for n, s in seconds.items()
    ) + ".\n"  # fmt: skip
    write_table(table, args.table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
