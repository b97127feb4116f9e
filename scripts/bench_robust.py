"""Outlier benchmark of the robust back end: graphs x added wrong loops x robust options x seeds.

Every cell (graph, outliers, seed, option) is solved once and cached as JSON under
``OUT/cells/``, so a long run can be stopped and resumed or split across processes (give each a
different ``--graphs``); PCM's decision is cached per (graph, outliers, seed) and shared by the
``pcm+`` options (its time is added to theirs). After each cell the summary
``bench_robust.md`` / ``.json`` is rewritten from all cached cells; ``bench_robust.png`` at the
end (or with ``--report``).

Metrics: ATE (rigid Umeyama alignment of positions, RMSE [m]) against the ground truth, or
against the outlier-free least-squares solve where a graph has none (intel); the ratio to the
outlier-free least-squares ATE; precision and recall of loop acceptance (a correct loop is one
of the graph's own loops, a wrong one a planted outlier; precision is 1 when nothing is
accepted); solve time [s]. ``--isam`` adds iSAM2 on city10000: per-step time and the final
error against the batch solve. ``--isam-kernels K ...`` solves the chosen graphs, levels and seeds
incrementally (iSAM2) with each kernel K instead of the batch grid, cached as
``OUT/cells/isam_<graph>_<kind>_<level>_<seed>_<K>.json``.

Usage::

    python scripts/bench_robust.py --out bench_out --graphs manhattan --levels 0 1000 --seeds 0
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import time
from pathlib import Path

import numpy as np

from loopgraph.backend.config import INCREMENTAL_OPTIONS, ROBUST_OPTIONS
from loopgraph.backend.graph_datasets import (
    VERTIGO_GRAPHS,
    WHEEL_GRAPHS,
    BenchmarkGraph,
    load_vertigo,
    load_wheel,
)
from loopgraph.backend.gtsam_adapter import optimize, optimize_incremental
from loopgraph.backend.outliers import OUTLIER_KINDS, add_outliers
from loopgraph.backend.pcm import pcm_inliers
from loopgraph.backend.solve import solve_robust
from loopgraph.eval.metrics import umeyama_alignment
from loopgraph.frontend.atomic import atomic_write, atomic_write_text
from loopgraph.frontend.datasets.data_root import data_root

__all__ = ["main", "ate_rmse", "precision_recall"]

GRAPHS = tuple(VERTIGO_GRAPHS) + tuple(WHEEL_GRAPHS)
LEVELS = (0, 10, 100, 500, 1000)
SEEDS = (0, 1, 2)


def ate_rmse(poses: np.ndarray, truth: np.ndarray) -> float:
    """RMSE [m] of positions after the best rigid alignment; poses (N, 3, 3) or (N, 4, 4)."""
    d = poses.shape[1] - 1
    est, ref = poses[:, :d, d], truth[:, :d, d]
    R, t, _ = umeyama_alignment(est, ref)
    return float(np.sqrt(np.mean(np.sum((est @ R.T + t - ref) ** 2, axis=1))))


def precision_recall(accepted: np.ndarray, is_outlier: np.ndarray) -> tuple[float, float]:
    """Precision and recall of accepting the correct loops (precision 1 if none accepted)."""
    tp = int(np.sum(accepted & ~is_outlier))
    n_acc, n_true = int(np.sum(accepted)), int(np.sum(~is_outlier))
    return (tp / n_acc if n_acc else 1.0), (tp / n_true if n_true else 1.0)


def _load(name: str, data_root: Path) -> BenchmarkGraph:
    if name in VERTIGO_GRAPHS:
        return load_vertigo(name, data_root / "posegraphs")
    import gtsam  # only to find the wheel's data folder

    files = WHEEL_GRAPHS[name]
    return load_wheel(name, gtsam.findExampleDataFile(files[0]), gtsam.findExampleDataFile(files[1]))


def _read(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.exists() else None


def _write(path: Path, data: dict) -> None:
    atomic_write_text(path, json.dumps(data, indent=1) + "\n")


def _clean_reference(bench: BenchmarkGraph, cells: Path) -> dict:
    """The outlier-free least-squares solve: its ATE and (without truth) its poses as reference."""
    path = cells / f"{bench.name}_clean.json"
    cached = _read(path)
    if cached is not None and (cells / f"{bench.name}_clean.npy").exists():
        return cached
    result = optimize(bench.graph, "none")
    with atomic_write(cells / f"{bench.name}_clean.npy", "wb") as handle:
        np.save(handle, result.poses)
    truth = bench.truth if bench.truth is not None else result.poses
    info = {
        "ate": ate_rmse(result.poses, truth),
        "seconds": result.seconds,
        "has_truth": bench.truth is not None,
    }
    _write(path, info)
    return info


def _pcm(graph, name: str, kind: str, level: int, seed: int, cells: Path) -> tuple[np.ndarray, float]:
    """PCM's kept loops and its time [s], cached per graph, outlier kind, level and seed."""
    path = cells / f"pcm_{name}_{kind}_{level}_{seed}.npz"
    if path.exists():
        data = np.load(path)
        return data["keep"], float(data["seconds"])
    tick = time.perf_counter()
    keep = pcm_inliers(graph) if graph.loops else np.zeros(0, dtype=bool)
    seconds = time.perf_counter() - tick
    with atomic_write(path, "wb") as handle:
        np.savez(handle, keep=keep, seconds=seconds)
    return keep, seconds


def _scores(bench, truth, level, seed, kind, result, is_outlier) -> dict:
    """What every cell records of a solve: where it ran, its ATE, precision and recall."""
    precision, recall = precision_recall(result.loop_accepted, is_outlier)
    where = {"graph": bench.name, "outliers": level, "seed": seed, "kind": kind}
    return {**where, "ate": ate_rmse(result.poses, truth), "precision": precision, "recall": recall}


def _cell(bench, truth, level, seed, option, kind, cells) -> dict:
    graph, is_outlier = add_outliers(bench.graph, level, kind, seed)
    extra, keep = 0.0, None
    if option.startswith("pcm+"):
        keep, extra = _pcm(graph, bench.name, kind, level, seed, cells)
    result = solve_robust(graph, option, keep=keep)
    return {
        **_scores(bench, truth, level, seed, kind, result, is_outlier),
        "option": option,
        "seconds": result.seconds + extra,
        "iterations": result.iterations,
        "accepted": int(result.loop_accepted.sum()),
        "loops": int(len(is_outlier)),
    }


def _cell_worker(args: tuple, queue) -> None:
    queue.put(_cell(*args))


def _timed_cell(args: tuple, timeout: float) -> dict | None:
    """``_cell(*args)`` in a child process; None when it runs past ``timeout`` seconds (then killed)."""
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=_cell_worker, args=(args, queue))
    child.start()
    try:
        return queue.get(timeout=timeout)
    except Exception:  # queue.Empty on time-out; the child is stopped below either way
        return None
    finally:
        child.join(1.0)
        if child.is_alive():
            child.kill()
            child.join()


def _summary(cells: Path) -> tuple[list[dict], dict]:
    """Rows of the cached cells averaged over seeds per (kind, graph, option, outliers)."""
    every = [json.loads(p.read_text()) for p in sorted(cells.glob("cell_*.json"))]
    late: dict[tuple, list[float]] = {}  # the time limits [s] the cells of a group ran past
    for r in every:
        if r.get("timed_out"):
            late.setdefault((r["kind"], r["graph"], r["option"], r["outliers"]), []).append(r["limit"])
    rows = [r for r in every if not r.get("timed_out")]
    clean = {p.name[: -len("_clean.json")]: json.loads(p.read_text()) for p in cells.glob("*_clean.json")}
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["kind"], r["graph"], r["option"], r["outliers"]), []).append(r)
    table = []
    for (kind, graph, option, level), rs in groups.items():
        ate = np.array([r["ate"] for r in rs])
        limits = late.pop((kind, graph, option, level), [])
        table.append(
            {
                "kind": kind,
                "graph": graph,
                "option": option,
                "outliers": level,
                "seeds": len(rs),
                "ate_mean": float(ate.mean()),
                "ate_max": float(ate.max()),
                # without truth the clean solve is the reference itself (ATE 0): no ratio
                "ate_ratio": float(ate.mean() / clean[graph]["ate"])
                if clean.get(graph, {}).get("has_truth")
                else None,
                "precision": float(np.mean([r["precision"] for r in rs])),
                "precision_min": float(np.min([r["precision"] for r in rs])),
                "recall": float(np.mean([r["recall"] for r in rs])),
                "recall_min": float(np.min([r["recall"] for r in rs])),
                "seconds": float(np.mean([r["seconds"] for r in rs])),
                "timed_out": len(limits),
                "limit": min(limits, default=None),
            }
        )
    for (kind, graph, option, level), limits in late.items():  # groups no cell of which finished
        row = {"kind": kind, "graph": graph, "option": option, "outliers": level}
        table.append({**row, "seeds": 0, "timed_out": len(limits), "limit": min(limits)})
    table.sort(key=lambda r: (_kind_order(r["kind"]), r["graph"], _order(r["option"]), r["outliers"]))
    return table, clean


def _kind_order(kind: str) -> int:
    return OUTLIER_KINDS.index(kind) if kind in OUTLIER_KINDS else len(OUTLIER_KINDS)


def _order(option: str) -> int:
    return ROBUST_OPTIONS.index(option) if option in ROBUST_OPTIONS else len(ROBUST_OPTIONS)


def _pivot_cell(r: dict | None) -> str:
    """One option at one level in the overview: ATE ratio (or ATE [m] without truth), P, R."""
    if r is None:
        return ""
    if not r["seeds"]:
        return f"timed out (> {r['limit']:.0f} s)"
    ate = f"{r['ate_mean']:.3f} m" if r["ate_ratio"] is None else f"{r['ate_ratio']:.3f}"
    late = f" ({r['timed_out']} t/o > {r['limit']:.0f} s)" if r["timed_out"] else ""
    return f"{ate} · {r['precision']:.3f} · {r['recall']:.3f}{late}"


def _overview(rows: list[dict], graph: str) -> list[str]:
    """Options x outlier levels of one graph and kind."""
    levels = sorted({r["outliers"] for r in rows})
    cells = {(r["option"], r["outliers"]): r for r in rows}
    lines = [f"### {graph}", "", "| option | " + " | ".join(f"{lv} outliers" for lv in levels) + " |"]
    lines.append("|---|" + "---:|" * len(levels))
    for option in sorted({r["option"] for r in rows}, key=_order):
        values = " | ".join(_pivot_cell(cells.get((option, lv))) for lv in levels)
        lines.append(f"| {option} | {values} |")
    return lines + [""]


def _full_row(r: dict) -> str:
    head = f"| {r['graph']} | {r['option']} | {r['outliers']} | {r['seeds']} |"
    if not r["seeds"]:
        return f"{head} timed out ({r['timed_out']} seeds, > {r['limit']:.0f} s) | | | | |"
    ratio = "" if r["ate_ratio"] is None else f"{r['ate_ratio']:.3f}"
    if r["timed_out"]:
        ratio += f" ({r['timed_out']} seeds timed out, > {r['limit']:.0f} s)"
    return (
        f"{head} {r['ate_mean']:.4f} | {ratio} | {r['precision']:.4f} ({r['precision_min']:.4f}) | "
        f"{r['recall']:.4f} ({r['recall_min']:.4f}) | {r['seconds']:.2f} |"
    )


def _isam_cell(bench, truth, level, seed, kernel, kind) -> dict:
    """One graph solved node by node with iSAM2 and one kernel: ATE, P / R and step times."""
    graph, is_outlier = add_outliers(bench.graph, level, kind, seed)
    result, steps = optimize_incremental(graph, kernel)
    return {
        **_scores(bench, truth, level, seed, kind, result, is_outlier),
        "kernel": kernel,
        "step_median_ms": float(np.median(steps) * 1e3),
        "step_max_ms": float(np.max(steps) * 1e3),
        "seconds": float(steps.sum()),
    }


def _isam_kernel_lines(cells: Path) -> list[str]:
    rows = [json.loads(p.read_text()) for p in sorted(cells.glob("isam_*.json"))]
    if not rows:
        return []
    lines = [
        "## iSAM2 with each kernel",
        "",
        "| graph | kind | outliers | seed | kernel | ATE [m] | P | R | step median [ms] | step max [ms] "
        "| total [s] |",
        "|---|---|---:|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    rows.sort(key=lambda r: (r["graph"], _kind_order(r["kind"]), r["outliers"], r["seed"], r["kernel"]))
    lines += [
        f"| {r['graph']} | {r['kind']} | {r['outliers']} | {r['seed']} | {r['kernel']} | {r['ate']:.4f} | "
        f"{r['precision']:.4f} | {r['recall']:.4f} | {r['step_median_ms']:.2f} | {r['step_max_ms']:.0f} | "
        f"{r['seconds']:.1f} |"
        for r in rows
    ]
    return lines + [""]


def _markdown(table: list[dict], clean: dict, isam: dict | None, isam_kernels: list[str] = ()) -> str:
    lines = [
        "# Robust back-end benchmark",
        "",
        "ATE: rigid-aligned position RMSE [m] vs ground truth (intel: vs its outlier-free "
        "least-squares solve); ratio: ATE / outlier-free least-squares ATE; P / R: precision / "
        "recall of loop acceptance, mean (min) over seeds; time: solve seconds incl. PCM. A cell "
        "that ran past the time limit is listed as timed out and left out of the means.",
        "",
    ]
    for graph in sorted(clean):
        c = clean[graph]
        lines.append(
            f"- {graph}: outlier-free least-squares ATE {c['ate']:.4f} m "
            f"({'vs truth' if c['has_truth'] else 'reference itself'}), {c['seconds']:.2f} s"
        )
    lines.append("")
    kinds = sorted({r["kind"] for r in table}, key=_kind_order)
    for kind in kinds:
        rows = [r for r in table if r["kind"] == kind]
        lines += [
            f"## {kind} outliers: overview",
            "",
            "Each cell: ATE ratio (ATE [m] against the clean solve where there is no truth) · "
            "precision · recall, means over the seeds run (the full table below gives the seed "
            "counts, minima and times).",
            "",
        ]
        for graph in sorted({r["graph"] for r in rows}):
            lines += _overview([r for r in rows if r["graph"] == graph], graph)
    for kind in kinds:
        lines += [
            f"## {kind} outliers: every cell",
            "",
            "| graph | option | outliers | seeds | ATE [m] | ratio | P (min) | R (min) | time [s] |",
            "|---|---|---:|---:|---:|---:|---:|---:|---:|",
        ]
        lines += [_full_row(r) for r in table if r["kind"] == kind]
        lines.append("")
    lines += isam_kernels
    if isam:
        lines += ["## iSAM2 on city10000", "", "| quantity | value |", "|---|---|"]
        lines += [f"| {k} | {v} |" for k, v in isam.items()]
    return "\n".join(lines) + "\n"


def _plot(table: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    graphs = sorted({r["graph"] for r in table})
    fig, axes = plt.subplots(4, len(graphs), figsize=(4 * len(graphs), 13), squeeze=False)
    table = [r for r in table if r["seeds"]]
    for col, graph in enumerate(graphs):
        rows = [r for r in table if r["graph"] == graph]
        for option in sorted({r["option"] for r in rows}, key=_order):
            rs = sorted((r for r in rows if r["option"] == option), key=lambda r: r["outliers"])
            x = [max(r["outliers"], 1) for r in rs]
            style = "--" if option.startswith("pcm+") else "-"
            # ATE ratio to the clean solve; without truth the ATE [m] against the clean solve
            ate = [r["ate_mean"] if r["ate_ratio"] is None else r["ate_ratio"] for r in rs]
            base = option.removeprefix("pcm+")  # one colour per base option; pcm+ dashed
            kw = {"marker": ".", "color": plt.cm.tab10(_order(base) % 10)}
            axes[0, col].plot(x, ate, style, label=option, **kw)
            axes[1, col].plot(x, [r["precision"] for r in rs], style, **kw)
            axes[2, col].plot(x, [r["recall"] for r in rs], style, **kw)
            axes[3, col].plot(x, [r["seconds"] for r in rs], style, **kw)
        axes[0, col].set_title(graph)
        for row, label in enumerate(("ATE / clean", "precision", "recall", "seconds")):
            axes[row, col].set_xscale("log")
            axes[row, col].set_ylabel(label)
            axes[row, col].grid(alpha=0.3)
        if all(r["ate_ratio"] is None for r in rows):  # ATE against the clean solve starts at 0
            axes[0, col].set_yscale("symlog", linthresh=1e-3)
            axes[0, col].set_ylim(bottom=0.0)
            axes[0, col].set_ylabel("ATE vs clean solve [m]")
        else:
            axes[0, col].set_yscale("log")
        axes[3, col].set_yscale("log")
        axes[3, col].set_xlabel("added outliers (0 plotted at 1)")
    axes[0, 0].legend(fontsize=6, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _report(out: Path, plot: bool) -> None:
    table, clean = _summary(out / "cells")
    isam = _read(out / "isam_city10000.json")
    kernels = _isam_kernel_lines(out / "cells")
    atomic_write_text(out / "bench_robust.md", _markdown(table, clean, isam, kernels))
    _write(out / "bench_robust.json", {"table": table, "clean": clean, "isam_city10000": isam})
    for kind in OUTLIER_KINDS if plot else ():
        rows = [r for r in table if r["kind"] == kind]
        if rows:  # bench_robust.png for random outliers, bench_robust_<kind>.png for the others
            _plot(rows, out / ("bench_robust.png" if kind == "random" else f"bench_robust_{kind}.png"))


def _isam(data_root: Path, out: Path) -> None:
    """iSAM2 on city10000 against a batch solve: per-step time, final error and pose gap."""
    bench = _load("city10000", data_root)
    result, steps = optimize_incremental(bench.graph)
    batch = optimize(bench.graph, "none")
    gap = np.linalg.norm(result.poses[:, :2, 2] - batch.poses[:, :2, 2], axis=1)
    _write(
        out / "isam_city10000.json",
        {
            "nodes": len(bench.graph),
            "loops": len(bench.graph.loops),
            "step_median_ms": float(np.median(steps) * 1e3),
            "step_max_ms": float(np.max(steps) * 1e3),
            "step_total_s": float(steps.sum()),
            "isam_final_error": result.final_error,
            "batch_final_error": batch.final_error,
            "batch_seconds": batch.seconds,
            "final_error_rel_diff": abs(result.final_error - batch.final_error) / batch.final_error,
            "max_position_gap_m": float(gap.max()),
            "isam_ate": ate_rmse(result.poses, bench.truth),
            "batch_ate": ate_rmse(batch.poses, bench.truth),
        },
    )


def _level_seeds(levels: list[int], seeds: list[int]) -> list[tuple[int, int]]:
    """(level, seed) pairs to run: the outlier-free level once, as seed 0 (no outliers, no seed)."""
    return [(level, seed) for level in levels for seed in (seeds if level else (0,))]


def _isam_kernels(bench: BenchmarkGraph, truth: np.ndarray, args: argparse.Namespace) -> None:
    """The ``--isam-kernels`` mode for one graph: every level, seed and kernel asked for."""
    for level, seed in _level_seeds(args.levels, args.seeds):
        for kernel in args.isam_kernels:
            path = args.out / "cells" / f"isam_{bench.name}_{args.kind}_{level}_{seed}_{kernel}.json"
            if not path.exists():
                row = _isam_cell(bench, truth, level, seed, kernel, args.kind)
                _write(path, row)
                print(f"  iSAM2 {level:5d} {seed} {kernel:8s} ATE {row['ate']:9.4f}  "
                      f"P {row['precision']:.3f}  R {row['recall']:.3f}  {row['seconds']:7.2f} s",
                      flush=True)  # fmt: skip
    _report(args.out, plot=False)


def main(argv: list[str] | None = None) -> int:
    """Run (or resume) the benchmark; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("bench_out"))
    parser.add_argument("--data-root", type=Path, default=None, help="data root (default $LOOPGRAPH_DATA)")
    parser.add_argument("--graphs", nargs="+", default=list(GRAPHS), choices=GRAPHS)
    parser.add_argument("--levels", nargs="+", type=int, default=list(LEVELS))
    parser.add_argument("--seeds", nargs="+", type=int, default=list(SEEDS))
    parser.add_argument("--options", nargs="+", default=list(ROBUST_OPTIONS), choices=ROBUST_OPTIONS)
    parser.add_argument("--kind", default="random", choices=OUTLIER_KINDS)
    parser.add_argument("--isam", action="store_true", help="also time iSAM2 on city10000")
    parser.add_argument(
        "--isam-kernels", nargs="+", default=None, choices=INCREMENTAL_OPTIONS, help="iSAM2 with each kernel"
    )
    parser.add_argument(
        "--cell-timeout", type=float, default=900.0, help="seconds a cell may run before it is timed out"
    )
    parser.add_argument("--report", action="store_true", help="only rewrite the summary and plot")
    args = parser.parse_args(argv)
    args.data_root = data_root(args.data_root)
    cells = args.out / "cells"
    cells.mkdir(parents=True, exist_ok=True)
    if args.report:
        _report(args.out, plot=True)
        return 0
    if args.isam and not (args.out / "isam_city10000.json").exists():
        _isam(args.data_root, args.out)
        _report(args.out, plot=False)
    for name in args.graphs:
        bench = _load(name, args.data_root)
        clean = _clean_reference(bench, cells)
        truth = bench.truth if bench.truth is not None else np.load(cells / f"{name}_clean.npy")
        print(
            f"{name}: {len(bench.graph)} nodes, {len(bench.graph.loops)} loops, clean ATE {clean['ate']:.4f}",
            flush=True,
        )
        if args.isam_kernels:
            _isam_kernels(bench, truth, args)
            continue
        for level, seed in _level_seeds(args.levels, args.seeds):
            for option in args.options:
                path = cells / f"cell_{name}_{args.kind}_{level}_{seed}_{option}.json"
                if path.exists():
                    continue
                tick = time.perf_counter()
                if option.startswith("pcm+"):  # PCM once per graph, outliers and seed, outside the limit
                    graph = add_outliers(bench.graph, level, args.kind, seed)[0]
                    _pcm(graph, name, args.kind, level, seed, cells)
                task = (bench, truth, level, seed, option, args.kind, cells)
                row = _timed_cell(task, args.cell_timeout)
                if row is None:
                    row = {"graph": name, "outliers": level, "seed": seed, "option": option,
                           "kind": args.kind, "timed_out": True, "limit": args.cell_timeout}  # fmt: skip
                    _write(path, row)
                    print(f"  {level:5d} {seed} {option:16s} timed out after "
                          f"{time.perf_counter() - tick:.0f} s", flush=True)  # fmt: skip
                    _report(args.out, plot=False)
                    continue
                _write(path, row)
                print(
                    f"  {level:5d} {seed} {option:16s} ATE {row['ate']:9.4f}  P {row['precision']:.3f}  "
                    f"R {row['recall']:.3f}  {row['seconds']:7.2f} s",
                    flush=True,
                )
                _report(args.out, plot=False)
    _report(args.out, plot=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
