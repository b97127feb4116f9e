"""Leave-one-building-out choice of the ``laser-bayes`` parameters changed for recall (issue 20).

Every configuration of a small grid runs through the whole pipeline (method -> pose graph ->
GNC; ``experiment_laser_bayes.run_case``) on the four shared CARMEN logs (``reference+noise``,
seed 0) and on the synthetic world (seeds 0, 1, 2). For each log held out, the configuration is
chosen on the other three logs and the synthetic world, and reported on the held-out log:

1. feasible: no accepted loop with a wrong pose (> 0.5 m or 0.1 rad off the reference) on the
   three tuning logs, and the synthetic world never ends worse than its odometry (ATE ratio
   <= 1 at every seed);
2. among the feasible ones the largest mean loop recall (3 m truth) on the tuning logs, then the
   smallest mean ATE ratio; when none is feasible, the fewest wrong-pose loops first.

The default configuration is the one the same rule picks with all four logs as tuning set.
Rows are cached in ``--out/cache.json`` (atomic writes) and reused: the command resumes.

Usage::

    PYTHONPATH=. python scripts/lobo_laser_bayes.py --out results/lobo_laser_bayes
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from experiment_laser_bayes import run_case  # noqa: E402

from loopgraph.frontend.atomic import atomic_write_text  # noqa: E402

LOGS = ("aces", "csail", "intel", "freiburg-079")
SYNTHETIC_SEEDS = (0, 1, 2)
# the parameters changed for recall and for the synthetic world's twin places; the first entry is
# the behaviour before issue 20 (with the faster verification)
GRID = {
    "today": {"accept_partners": False, "track_window": 0, "odometry_sigma_xy_quadratic": 3e-4},
    "track10": {"accept_partners": True, "track_window": 10, "odometry_sigma_xy_quadratic": 3e-4},
    "linear gate": {"accept_partners": False, "track_window": 0, "odometry_sigma_xy_quadratic": 0.0},
    "track10, linear gate": {"accept_partners": True, "track_window": 10, "odometry_sigma_xy_quadratic": 0.0},
}


def cases() -> list[tuple[str, dict]]:
    """(grid name, case) for every run: the synthetic world and the small logs first, Freiburg last."""

    def case(log: str, seed: int, method: dict) -> dict:
        odometry = "synthetic" if log == "synthetic" else "reference+noise"
        return {"group": "lobo", "log": log, "odometry": odometry, "seed": seed, "method": method}

    out = []
    for name, method in GRID.items():
        out += [(name, case("synthetic", s, method)) for s in SYNTHETIC_SEEDS]
        out += [(name, case(log, 0, method)) for log in LOGS[:-1]]
    return out + [(name, case(LOGS[-1], 0, method)) for name, method in GRID.items()]


def choose(rows: dict, tuning: tuple[str, ...]) -> str:
    """The grid entry the selection rule of the module docstring picks on ``tuning`` logs."""

    def key(name: str):
        logs = [rows[name][log] for log in tuning]
        synthetic = [rows[name][f"synthetic/{s}"] for s in SYNTHETIC_SEEDS]
        wrong = sum(r["wrong_pose_loops"] for r in logs)
        feasible = wrong == 0 and all((r["ate_ratio"] or 0) <= 1.0 for r in synthetic)
        recall = np.mean([r["loop_recall"] or 0.0 for r in logs])
        ratio = np.mean([r["ate_ratio"] for r in logs])
        return (not feasible, wrong if not feasible else 0, -recall, ratio)

    return min(rows, key=key)


def _cell(r: dict) -> str:
    prec = "n/a" if r["loop_precision"] is None else f"{r['loop_precision']:.2f}"
    return (
        f"{r['ate_ratio']:.3f} / {r['loop_recall'] or 0:.3f} / {r['wrong_pose_loops']} / {prec} / "
        f"{r['cpu_ms_per_scan']:.0f}"
    )


def report(rows: dict) -> str:
    """Markdown: every grid entry on every case, then the leave-one-building-out choices."""
    complete = {n: r for n, r in rows.items() if len(r) == len(LOGS) + len(SYNTHETIC_SEEDS)}
    lines = [
        "Cells: ATE ratio / recall (3 m truth) / wrong-pose loops / precision (3 m truth) / CPU ms per scan.",
        "",
        "| configuration | "
        + " | ".join(LOGS)
        + " | "
        + " | ".join(f"synthetic {s}" for s in SYNTHETIC_SEEDS)
        + " |",
        "|---|" + "---|" * (len(LOGS) + len(SYNTHETIC_SEEDS)),
    ]
    for name in GRID:
        if name not in rows:
            continue
        cells = [_cell(rows[name][k]) if k in rows[name] else "-" for k in LOGS]
        cells += [
            _cell(rows[name][f"synthetic/{s}"]) if f"synthetic/{s}" in rows[name] else "-"
            for s in SYNTHETIC_SEEDS
        ]
        lines.append(f"| {name} (`{json.dumps(GRID[name])}`) | " + " | ".join(cells) + " |")
    if len(complete) == len(GRID):
        lines += [
            "",
            "| held out | chosen on the other three + synthetic | held-out ATE ratio | recall | wrong pose "
            "| precision (3 m) |",
            "|---|---|---:|---:|---:|---:|",
        ]
        for held in LOGS:
            name = choose(complete, tuple(log for log in LOGS if log != held))
            r = complete[name][held]
            prec = "n/a" if r["loop_precision"] is None else f"{r['loop_precision']:.3f}"
            lines.append(
                f"| {held} | {name} | {r['ate_ratio']:.3f} | {r['loop_recall'] or 0:.3f} | "
                f"{r['wrong_pose_loops']} | {prec} |"
            )
        lines += ["", f"Chosen with all four logs as tuning set (the default): **{choose(complete, LOGS)}**."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Run (or reuse) every case and write ``report.md`` into ``--out``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    cache = args.out / "cache.json"
    rows: dict = json.loads(cache.read_text()) if cache.exists() else {}
    for name, case in cases():
        key = case["log"] if case["log"] != "synthetic" else f"synthetic/{case['seed']}"
        if key in rows.get(name, {}):
            continue
        rows.setdefault(name, {})[key] = run_case(case)
        atomic_write_text(cache, json.dumps(rows, indent=1))
        r = rows[name][key]
        print(name, key, _cell(r), flush=True)
        atomic_write_text(args.out / "report.md", report(rows))
    text = report(rows)
    atomic_write_text(args.out / "report.md", text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
