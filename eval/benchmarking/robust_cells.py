"""The robust benchmark's cells: one solve per (graph, outliers, seed, option), scored and cached.

Every cell is cached as JSON under a ``cells`` folder, so a long run can be stopped and resumed
or split across processes; PCM's decision is cached per (graph, outlier kind, level, seed) and
shared by the ``pcm+`` options (its time is added to theirs).

Scores: ATE (``eval.metrics.ate_rmse``, rigid alignment) against the ground truth, or against
the outlier-free least-squares solve where a graph has none (intel); precision and recall of
loop acceptance (``precision_recall``); solve time [s].
"""

from __future__ import annotations

import json
import multiprocessing
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from loopgraph.backend.config import BackendConfig
from loopgraph.backend.graph_datasets import BenchmarkGraph
from loopgraph.backend.gtsam_adapter import optimize, optimize_incremental
from loopgraph.backend.pcm import pcm_inliers
from loopgraph.backend.solve import solve_incremental, solve_robust
from loopgraph.eval.benchmarking.wrong_loops import add_outliers
from loopgraph.eval.metrics import ate_rmse
from loopgraph.frontend.atomic import atomic_write, atomic_write_text

__all__ = [
    "precision_recall",
    "read_json",
    "write_json",
    "clean_reference",
    "level_seeds",
    "run_grid",
    "run_isam_kernels",
    "isam_city10000",
]


def precision_recall(accepted: np.ndarray, is_outlier: np.ndarray) -> tuple[float, float]:
    """Precision and recall of accepting the correct loops (precision 1 if none accepted).

    Parameters
    ----------
    accepted, is_outlier : ndarray, shape (L,), bool
        Per loop: accepted by the solve; planted (``add_outliers``'s mask).
    """
    tp = int(np.sum(accepted & ~is_outlier))
    n_acc, n_true = int(np.sum(accepted)), int(np.sum(~is_outlier))
    return (tp / n_acc if n_acc else 1.0), (tp / n_true if n_true else 1.0)


def read_json(path: Path) -> dict | None:
    """The JSON object cached at ``path``, None when there is none."""
    return json.loads(path.read_text()) if path.exists() else None


def write_json(path: Path, data: dict) -> None:
    """Cache ``data`` at ``path`` (atomically)."""
    atomic_write_text(path, json.dumps(data, indent=1) + "\n")


def clean_reference(bench: BenchmarkGraph, cells: Path) -> dict:
    """The outlier-free least-squares solve: its ATE and (without truth) its poses as reference.

    Cached as ``<name>_clean.json`` (``ate``, ``seconds``, ``has_truth``) and ``<name>_clean.npy``
    (the poses) in ``cells``.
    """
    path = cells / f"{bench.name}_clean.json"
    cached = read_json(path)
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
    write_json(path, info)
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


def level_seeds(levels: Sequence[int], seeds: Sequence[int]) -> list[tuple[int, int]]:
    """(level, seed) pairs to run: the outlier-free level once, as seed 0 (no outliers, no seed)."""
    return [(level, seed) for level in levels for seed in (seeds if level else (0,))]


def run_grid(
    bench: BenchmarkGraph,
    truth: np.ndarray,
    cells: Path,
    levels: Sequence[int],
    seeds: Sequence[int],
    options: Sequence[str],
    kind: str,
    timeout: float,
    after_cell: Callable[[], None] = lambda: None,
) -> None:
    """Solve every missing batch cell ``cell_<graph>_<kind>_<level>_<seed>_<option>.json``.

    Parameters
    ----------
    bench : BenchmarkGraph
        The graph (its outlier-free version).
    truth : ndarray
        Poses the ATE is measured against (the truth, or the clean solve's poses).
    cells : Path
        Cache folder.
    levels, seeds, options, kind
        Numbers of wrong loops, seeds, robust options and the outlier kind (``OUTLIER_KINDS``).
    timeout : float
        Seconds a cell may run; one that runs longer is cached as ``timed_out``.
    after_cell : callable
        Called after each new cell (the script rewrites its summary there).
    """
    for level, seed in level_seeds(levels, seeds):
        for option in options:
            path = cells / f"cell_{bench.name}_{kind}_{level}_{seed}_{option}.json"
            if path.exists():
                continue
            tick = time.perf_counter()
            if option.startswith("pcm+"):  # PCM once per graph, outliers and seed, outside the limit
                graph = add_outliers(bench.graph, level, kind, seed)[0]
                _pcm(graph, bench.name, kind, level, seed, cells)
            row = _timed_cell((bench, truth, level, seed, option, kind, cells), timeout)
            if row is None:
                row = {"graph": bench.name, "outliers": level, "seed": seed, "option": option,
                       "kind": kind, "timed_out": True, "limit": timeout}  # fmt: skip
                write_json(path, row)
                print(f"  {level:5d} {seed} {option:16s} timed out after "
                      f"{time.perf_counter() - tick:.0f} s", flush=True)  # fmt: skip
                after_cell()
                continue
            write_json(path, row)
            print(
                f"  {level:5d} {seed} {option:16s} ATE {row['ate']:9.4f}  P {row['precision']:.3f}  "
                f"R {row['recall']:.3f}  {row['seconds']:7.2f} s",
                flush=True,
            )
            after_cell()


def _isam_cell(bench, truth, level, seed, kernel, kind) -> dict:
    """One graph solved node by node with iSAM2 and one kernel: ATE, P / R and step times."""
    graph, is_outlier = add_outliers(bench.graph, level, kind, seed)
    result, steps = solve_incremental(graph, BackendConfig(robust=kernel, incremental=True))
    return {
        **_scores(bench, truth, level, seed, kind, result, is_outlier),
        "kernel": kernel,
        "step_median_ms": float(np.median(steps) * 1e3),
        "step_max_ms": float(np.max(steps) * 1e3),
        "seconds": float(steps.sum()),
        "total_seconds": result.seconds,  # with the final updates (and staged's end-of-run decision)
    }


def run_isam_kernels(
    bench: BenchmarkGraph,
    truth: np.ndarray,
    cells: Path,
    levels: Sequence[int],
    seeds: Sequence[int],
    kernels: Sequence[str],
    kind: str,
) -> None:
    """Solve every missing iSAM2 cell ``isam_<graph>_<kind>_<level>_<seed>_<kernel>.json``."""
    for level, seed in level_seeds(levels, seeds):
        for kernel in kernels:
            path = cells / f"isam_{bench.name}_{kind}_{level}_{seed}_{kernel}.json"
            if not path.exists():
                row = _isam_cell(bench, truth, level, seed, kernel, kind)
                write_json(path, row)
                print(f"  iSAM2 {level:5d} {seed} {kernel:8s} ATE {row['ate']:9.4f}  "
                      f"P {row['precision']:.3f}  R {row['recall']:.3f}  {row['seconds']:7.2f} s",
                      flush=True)  # fmt: skip


def isam_city10000(bench: BenchmarkGraph, path: Path) -> None:
    """iSAM2 on city10000 against a batch solve: per-step time, final error and pose gap, to ``path``."""
    result, steps = optimize_incremental(bench.graph)
    batch = optimize(bench.graph, "none")
    gap = np.linalg.norm(result.poses[:, :2, 2] - batch.poses[:, :2, 2], axis=1)
    write_json(
        path,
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
