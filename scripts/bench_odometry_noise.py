"""Odometry noise in ``process``: which odometry covariance lets the back end keep the right loops.

Each front end runs ONCE per case (``loopgraph.process`` with the default back end, no output
folder); its hypotheses, odometry, reference, stamps and loop truth are pickled under
``CACHE/frontend/CASE.pkl`` (atomic writes). Then only the back end is re-solved for every
odometry-noise variant (``variants``) with ``staged`` (``backend.pipeline.build_and_solve``, the
call ``process`` makes), and with ``gnc`` for today's fixed sigmas and every variant the
selection picks; each row is cached in ``CACHE/rows.json``, so the command resumes.

Selection (leave one out, ``choose``): five groups, the four CARMEN logs (``laser-bayes``,
``reference+noise``, seed 0) and the synthetic world (default method and ``fs``, seeds 0-2); Intel
seeds 1-2 are reported outside the rule. For each group held out, the variant is chosen on the
others and reported on it; the default is the one chosen on all five. Feasible (``_feasible``): no
tuning case loses loop precision against today's sigmas, no CARMEN log keeps more wrong-pose
loops, the synthetic world's mean ATE ratio over its seeds (per method) is not above today's;
among the feasible, the smallest mean over groups of the mean ``staged`` ATE ratio.
``chain_calibration`` measures how well each variant states the odometry's real error over
windows of 1, 30 and 300 steps.

Usage::

    OMP_NUM_THREADS=1 nice -n 5 python scripts/bench_odometry_noise.py --cache DIR [--table FILE.md]
        [--frontend-only] [--cases NAME ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import pickle
import sys
import time
from pathlib import Path
from types import SimpleNamespace

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

from loopgraph.frontend.atomic import atomic_write_bytes, atomic_write_text  # noqa: E402
from loopgraph.frontend.datasets.data_root import data_root  # noqa: E402

CARMEN_LOGS = ("intel", "aces", "csail", "freiburg-079")


def _carmen(log: str, seed: int) -> dict:
    return {
        "name": f"{log}-s{seed}",
        "group": log if seed == 0 else "extra",
        "source": str(data_root() / "carmen" / f"{log}-corrected.log.gz"),
        "method": None,  # the default: laser-bayes on scans
        "options": {"odometry": "reference+noise", "seed": seed},
    }


def _synthetic(method: str | None, seed: int) -> dict:
    label = method or "default"
    return {
        "name": f"synthetic-{label}-s{seed}",
        "group": "synthetic",
        "source": "synthetic",
        "method": method,
        "options": {"seed": seed},
    }


CASES = [
    *(_carmen(log, 0) for log in ("csail", "freiburg-079", "intel", "aces")),
    *(_synthetic(m, s) for m in (None, "fs") for s in (0, 1, 2)),
    *(_carmen("intel", s) for s in (1, 2)),
]


def _frontend_path(cache: Path, case: dict) -> Path:
    return cache / "frontend" / f"{case['name']}.pkl"


def _plain_hypothesis(h) -> dict:
    fields = {f.name: getattr(h, f.name) for f in dataclasses.fields(h)}
    return {**fields, "evidence": dict(h.evidence)}


def _truth_pairs(truth: np.ndarray | None) -> np.ndarray | None:
    """The (i, j) pairs of a loop truth matrix, shape (K, 2), int (the matrix is N x N)."""
    return None if truth is None else np.argwhere(truth)


def run_frontend_cell(case: dict, cache: Path) -> dict:
    """The case's front end through ``loopgraph.process`` (default back end), pickled once."""
    path = _frontend_path(cache, case)
    if path.exists():
        return pickle.loads(path.read_bytes())
    import loopgraph

    tick = time.perf_counter()
    result = loopgraph.process(case["source"], method=case["method"], dataset_options=case["options"])
    run = result.run
    cell = {
        "case": case,
        "method": result.config.method.name,
        "stamps": run.stamps,
        "odometry": run.odometry,
        "ground_truth": run.ground_truth,
        # LoopHypothesis holds a read-only mapping (not picklable): stored as plain fields
        "hypotheses": [_plain_hypothesis(h) for h in run.hypotheses],
        "loop_truth": _truth_pairs(result.sequence.loop_truth),
        "provenance": {k: str(v) for k, v in result.sequence.provenance.items()},
        "metrics": result.metrics,
        "seconds": time.perf_counter() - tick,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, pickle.dumps(cell))
    return cell


SYNTHETIC_SLACK = 1.0
"""A variant is feasible only if, for each method, the synthetic world's mean ATE ratio over the
seeds is at most this many times today's (the target: the synthetic world does not get worse)."""
FIXED_TODAY = {"odometry_noise": "fixed", "odometry_sigmas": (0.02, 0.02, 0.01)}
TODAY = "fixed 0.02/0.01"
"""The variant the rule compares with (``_feasible``): the sigmas ``process`` stated before."""
BASE_ALPHAS = (0.01, 0.005, 0.02, 0.002)
ALPHA_SCALES = (0.5, 1.0, 2.0, 3.0, 4.0)
HEADING_DRIFT = 0.003
DRIFT_LENGTHS = (0.0, 10.0, 30.0, 50.0, 100.0, 300.0, 1000.0)


def variants() -> dict[str, dict]:
    """Every odometry-noise variant: name -> ``BackendConfig`` fields."""
    out = {
        "fixed 0.02/0.01": FIXED_TODAY,
        "fixed 0.05/0.03": {"odometry_noise": "fixed", "odometry_sigmas": (0.05, 0.05, 0.03)},
    }
    for k in ALPHA_SCALES:
        for length in DRIFT_LENGTHS:
            drift = HEADING_DRIFT if length > 0 else 0.0
            out[f"motion x{k:g}, drift {drift:g} rad/m over {length:g} m"] = {
                "odometry_noise": "motion",
                "odometry_alphas": tuple(k * a for a in BASE_ALPHAS),
                "odometry_heading_drift": drift,
                "odometry_drift_length": length,
            }
    return out


def _loop_truth(cell: dict) -> np.ndarray | None:
    pairs = cell["loop_truth"]
    if pairs is None:
        return None
    n = len(cell["stamps"])
    truth = np.zeros((n, n), dtype=bool)
    truth[pairs[:, 0], pairs[:, 1]] = True
    return truth


def solve_cell(cell: dict, fields: dict, robust: str) -> dict:
    """The back end alone on a cached front end: figures as ``metrics.json`` states them."""
    from loopgraph.backend.config import BackendConfig
    from loopgraph.backend.pipeline import PipelineResult, build_and_solve
    from loopgraph.backend.topology import build_topology
    from loopgraph.eval.outputs import run_metrics
    from loopgraph.frontend.types import LoopHypothesis

    config = BackendConfig(robust=robust, **fields)
    hypotheses = [LoopHypothesis(**h) for h in cell["hypotheses"]]
    tick = time.perf_counter()
    graph, result, _ = build_and_solve(cell["odometry"], hypotheses, cell["stamps"], config)
    seconds = time.perf_counter() - tick
    accepted = [(c.i, c.j) for c, ok in zip(graph.loops, result.loop_accepted, strict=True) if ok]
    topology = build_topology(result.poses, accepted, config.place_radius)
    timing = {"frontend": 0.0, "backend": seconds, "topology": 0.0, "total": seconds}
    run = PipelineResult(
        cell["stamps"], cell["odometry"], result.poses, cell["ground_truth"], [], hypotheses, graph, result,
        topology, timing,
    )  # fmt: skip
    sequence = SimpleNamespace(loop_truth=_loop_truth(cell), provenance=cell["provenance"])
    m = run_metrics(sequence, run)
    keys = ("ate_rmse_odometry", "ate_rmse_optimized", "ate_ratio", "loops_proposed", "loops_accepted",
            "loop_wrong_pose", "loop_precision", "loop_recall")  # fmt: skip
    return {**{k: m.get(k) for k in keys}, "seconds": seconds}


def _adjoint(T: np.ndarray) -> np.ndarray:
    """SE(2) adjoint of ``T`` in GTSAM's ``(x, y, theta)`` tangent, shape (3, 3)."""
    A = np.eye(3)
    A[:2, :2] = T[:2, :2]
    A[0, 2], A[1, 2] = T[1, 2], -T[0, 2]
    return A


def chain_calibration(cell: dict, fields: dict, windows: tuple[int, ...] = (1, 30, 300)) -> dict[int, float]:
    """Mean squared Mahalanobis error of the odometry over ``W`` steps against the reference.

    For windows of ``W`` increments (starts every ``max(W // 3, 7)`` nodes) the composed odometry
    is compared with the reference's relative pose (``se2_log``, the end's tangent) under the
    covariance the variant states, propagated along the chain. A calibrated model gives 3 (the
    tangent's dimension); far above 3 at long windows is the drift a per-step model misses,
    which a loop closing over that path meets in the back end's chi-square gate.
    """
    from loopgraph.backend.config import BackendConfig
    from loopgraph.backend.odometry_covariance import odometry_noise
    from loopgraph.frontend.geometry import inverse, relative, se2_log

    odo, ref = cell["odometry"], cell["ground_truth"]
    noise = odometry_noise(odo, BackendConfig(**fields))
    cov = np.broadcast_to(np.diag(noise**2), (len(odo) - 1, 3, 3)) if noise.ndim == 1 else noise
    steps = relative(odo[:-1], odo[1:])
    out = {}
    for w in windows:
        r2 = []
        for start in range(0, len(odo) - w, max(w // 3, 7)):
            sigma, to_end = np.zeros((3, 3)), np.eye(3)
            for k in range(start + w - 1, start - 1, -1):  # increment k seen from the window's end
                A = _adjoint(inverse(to_end))
                sigma += A @ cov[k] @ A.T
                to_end = steps[k] @ to_end
            xi = se2_log(relative(relative(odo[start], odo[start + w]), relative(ref[start], ref[start + w])))
            r2.append(float(xi @ np.linalg.solve(sigma, xi)))
        out[w] = float(np.mean(r2))
    return out


def _with_and_without_drift(name: str) -> list[str]:
    """``name`` and the same motion variant without the drift term (``name`` alone if fixed)."""
    if not name.startswith("motion"):
        return [name]
    return [name, name.split(",")[0] + ", drift 0 rad/m over 0 m"]


def calibration_table(cells: dict[str, dict], names: list[str], cache: Path) -> str:
    """Markdown: ``chain_calibration`` of each variant on the seed-0 cases (cached)."""
    path = cache / "calibration.json"
    done = json.loads(path.read_text()) if path.exists() else {}
    grid = variants()
    lines = [
        "",
        "Chain calibration: mean r^2 of the odometry over W steps against the reference, under the "
        "stated covariance (3 when calibrated).",
        "",
        "| variant | case | W = 1 | W = 30 | W = 300 |",
        "|---|---|---|---|---|",
    ]
    for name in names:
        for case, cell in cells.items():
            if not case.endswith("-s0") or "-fs-" in case:
                continue
            key = f"{case} | {name}"
            if key not in done:
                done[key] = {str(w): r2 for w, r2 in chain_calibration(cell, grid[name]).items()}
                atomic_write_text(path, json.dumps(done, indent=1, sort_keys=True))
            r = done[key]
            lines.append(f"| {name} | {case} | {r['1']:.1f} | {r['30']:.1f} | {r['300']:.1f} |")
    return "\n".join(lines) + "\n"


def _rows_path(cache: Path) -> Path:
    return cache / "rows.json"


def load_rows(cache: Path) -> dict[str, dict]:
    path = _rows_path(cache)
    return json.loads(path.read_text()) if path.exists() else {}


def row_key(case: str, variant: str, robust: str) -> str:
    return f"{case} | {variant} | {robust}"


def solve_rows(cells: dict[str, dict], names: list[str], robust: str, cache: Path, rows: dict,
               grid: dict[str, dict] | None = None) -> None:  # fmt: skip
    """Solve (and cache) every (case, variant) pair missing from ``rows``; ``grid``: name ->
    ``BackendConfig`` fields (default ``variants()``)."""
    grid = variants() if grid is None else grid
    for case, cell in cells.items():
        for name in names:
            key = row_key(case, name, robust)
            if key in rows:
                continue
            rows[key] = solve_cell(cell, grid[name], robust)
            atomic_write_text(_rows_path(cache), json.dumps(rows, indent=1, sort_keys=True))
            r = rows[key]
            print(f"{key}: ratio {r['ate_ratio']:.4f}, kept {r['loops_accepted']}/{r['loops_proposed']}, "
                  f"wrong {r['loop_wrong_pose']}, {r['seconds']:.1f} s", flush=True)  # fmt: skip


def _group_score(rows: dict, cases: list[dict], name: str, groups: set[str]) -> float:
    """Mean over ``groups`` of the mean staged ATE ratio of the group's cases."""
    per_group = []
    for group in sorted(groups):
        ratios = [rows[row_key(c["name"], name, "staged")]["ate_ratio"] for c in cases if c["group"] == group]
        per_group.append(float(np.mean(ratios)))
    return float(np.mean(per_group))


def _feasible(rows: dict, cases: list[dict], name: str, groups: set[str], baseline: str = TODAY) -> bool:
    """No tuning case has a lower loop precision than with ``baseline``, no CARMEN log keeps
    more wrong-pose loops (on the synthetic world ``fs``'s coarse loop poses count as wrong poses
    while their frames are right: there the frame truth alone decides), and the synthetic world
    (when tuned on) does not end worse on the mean over its seeds."""
    for c in cases:
        if c["group"] not in groups:
            continue
        new = rows[row_key(c["name"], name, "staged")]
        old = rows[row_key(c["name"], baseline, "staged")]
        if c["group"] != "synthetic" and (new["loop_wrong_pose"] or 0) > (old["loop_wrong_pose"] or 0):
            return False
        if old["loop_precision"] is not None and (new["loop_precision"] or 0.0) < old["loop_precision"]:
            return False
    if "synthetic" in groups:  # per method, the mean over the seeds (one seed moves by +-15 %)
        for method in {c["method"] for c in cases if c["group"] == "synthetic"}:
            same = [c["name"] for c in cases if c["group"] == "synthetic" and c["method"] == method]
            new_mean = np.mean([rows[row_key(n, name, "staged")]["ate_ratio"] for n in same])
            old_mean = np.mean([rows[row_key(n, baseline, "staged")]["ate_ratio"] for n in same])
            if new_mean > SYNTHETIC_SLACK * old_mean:
                return False
    return True


def choose(rows: dict, cases: list[dict], names: list[str], groups: set[str], baseline: str = TODAY) -> str:
    """The variant with the smallest group-mean staged ATE ratio among the feasible ones on ``groups``
    (feasible against ``baseline``)."""
    feasible = [n for n in names if _feasible(rows, cases, n, groups, baseline)] or names
    return min(feasible, key=lambda n: _group_score(rows, cases, n, groups))


def fold_choices(
    rows: dict, cases: list[dict], names: list[str], baseline: str = TODAY
) -> tuple[str, set[str]]:
    """The variant ``choose`` picks on every group (the default), and the set of those it picks
    with each group held out, the default among them."""
    groups = {c["group"] for c in cases if c["group"] != "extra"}
    default = choose(rows, cases, names, groups, baseline)
    return default, {choose(rows, cases, names, groups - {held}, baseline) for held in groups} | {default}


def write_table(table: str, path: Path | None) -> None:
    """Print the markdown ``table`` and, with ``path``, write it there (atomically)."""
    print(table)
    if path is not None:
        atomic_write_text(path, table)


def _cell(row: dict) -> str:
    kept = f"{row['loops_accepted']}/{row['loops_proposed']}"
    return f"{row['ate_ratio']:.4f} ({kept}, {row['loop_wrong_pose']} wrong)"


def report(cases: list[dict], rows: dict, names: list[str], baseline: str = TODAY) -> str:
    """Markdown: the leave-one-out choices (against ``baseline``), then every variant on every case."""
    groups = sorted({c["group"] for c in cases if c["group"] != "extra"})
    default = choose(rows, cases, names, set(groups), baseline)
    lines = [
        "Leave one out: the variant chosen on the other groups, reported on the held-out group "
        f"(staged, then gnc with the same variant, then staged and gnc with {baseline}). "
        "Cell: ATE ratio (loops kept / proposed, kept loops with a wrong pose).",
        "",
        "| held out | chosen on the others | case | staged | gnc (same) | staged, baseline | gnc, baseline |",
        "|---|---|---|---|---|---|---|",
    ]
    for held in groups:
        chosen = choose(rows, cases, names, set(groups) - {held}, baseline)
        for c in (c for c in cases if c["group"] == held):
            get = lambda n, r, c=c: _cell(rows[row_key(c["name"], n, r)])  # noqa: E731
            lines.append(
                f"| {held} | {chosen} | {c['name']} | {get(chosen, 'staged')} | {get(chosen, 'gnc')} | "
                f"{get(baseline, 'staged')} | {get(baseline, 'gnc')} |"
            )
    lines += ["", f"Chosen on all groups (the default): **{default}**.", ""]
    header = "| variant | score | " + " | ".join(c["name"] for c in cases) + " |"
    lines += [header, "|" + "---|" * (len(cases) + 2)]
    for robust in ("staged", "gnc"):
        for n in names:
            if not all(row_key(c["name"], n, robust) in rows for c in cases):
                continue
            score = _group_score(rows, cases, n, set(groups)) if robust == "staged" else float("nan")
            cells = " | ".join(_cell(rows[row_key(c["name"], n, robust)]) for c in cases)
            lines.append(f"| {robust}: {n} | {score:.4f} | {cells} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cache", type=Path, required=True, help="cache folder (outside the repo)")
    parser.add_argument("--frontend-only", action="store_true", help="only run and cache the front ends")
    parser.add_argument("--cases", nargs="*", default=None, help="case names (default: all)")
    parser.add_argument("--table", type=Path, default=None, help="write the markdown table here")
    args = parser.parse_args(argv)
    logging.disable(logging.WARNING)
    cases = [c for c in CASES if args.cases is None or c["name"] in args.cases]
    for case in cases:
        cell = run_frontend_cell(case, args.cache)
        m = cell["metrics"]
        print(
            f"{case['name']}: {len(cell['hypotheses'])} hypotheses, ATE ratio {m.get('ate_ratio')}, "
            f"kept {m.get('loops_accepted')}, {cell['seconds']:.0f} s",
            flush=True,
        )
    if args.frontend_only:
        return 0
    cells = {c["name"]: run_frontend_cell(c, args.cache) for c in cases}
    rows = load_rows(args.cache)
    names = list(variants())
    solve_rows(cells, names, "staged", args.cache, rows)
    # gnc only where the report compares with it: today's sigmas and every variant a fold chooses
    default, chosen = fold_choices(rows, cases, names)
    solve_rows(cells, ["fixed 0.02/0.01", *sorted(chosen)], "gnc", args.cache, rows)
    table = report(cases, rows, names)
    # the motion model at the scale the simulator's alphas are close to (x1), and the chosen one
    calibrated = _with_and_without_drift("motion x1, drift 0.003 rad/m over 50 m")
    fixed = ["fixed 0.02/0.01", "fixed 0.05/0.03"]
    table += calibration_table(cells, [*fixed, *calibrated, *_with_and_without_drift(default)], args.cache)
    write_table(table, args.table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
