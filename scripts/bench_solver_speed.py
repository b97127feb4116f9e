"""Solver speed of the slow robust options, old path against new on the same graph in one process.

``switchable``
    "before" is gtsam's C++ ``LevenbergMarquardtOptimizer`` on the adapter's switchable graph
    (what ``optimize`` ran until the Python-driven loop ``solvers._python_lm``), "after" is
    ``optimize(graph, "switchable")``. With ``--tolerances`` the new path is also run at looser
    LM relative tolerances, to see whether the default 1e-6 runs more iterations than the
    decisions need.
``gnc``, ``gnc-gm``
    gtsam's ``GncLMOptimizer`` as ``optimize`` runs it, with the inner LM's per-iteration summary
    captured to count the inner iterations and linear solves of every GNC step; then candidate
    settings (``--gnc-settings``): a looser inner relative tolerance, a bounded inner iteration
    count, and warm-started GNC steps (a Python copy of gtsam's GNC loop that starts each inner
    LM at the previous step's solution instead of at the initial guess).

Every row: seconds, iterations, ATE (rigid-aligned position RMSE [m] against the truth, or
against the outlier-free least-squares solve for intel), loops accepted, planted loops
accepted, and against the first row of its block: decisions that differ and the max abs
difference of loop weights and of pose entries.

Usage::

    python scripts/bench_solver_speed.py --graph intel --outliers 100 --option switchable
    python scripts/bench_solver_speed.py --graph manhattan --outliers 100 --option gnc --gnc-settings
"""

from __future__ import annotations

import argparse
import re
import time
from dataclasses import dataclass
from pathlib import Path

import gtsam
import numpy as np
from scipy.stats import chi2

from loopgraph.backend import gtsam_adapter as ga
from loopgraph.backend.graph_datasets import VERTIGO_GRAPHS, load_vertigo
from loopgraph.backend.gtsam_adapter import batch, factors, solvers
from loopgraph.backend.pose_graph import OptimizationResult, PoseGraph
from loopgraph.eval.benchmarking.wrong_loops import add_outliers
from loopgraph.eval.metrics import ate_rmse
from loopgraph.frontend.datasets.data_root import data_root

__all__ = ["main"]

_P = 0.99  # optimize's default inlier_probability


@dataclass(frozen=True)
class Row:
    label: str
    result: OptimizationResult
    note: str = ""


def _result(graph: PoseGraph, problem, base: str, values, weights, iterations: int, seconds: float):
    """An ``OptimizationResult`` the way ``optimize`` reports one (default settings)."""
    settings = (ga.kernel_width(graph.dim, _P), 1.0, float(chi2.ppf(_P, graph.dim)))
    return batch.make_result(graph, problem, base, values, weights, settings, iterations, seconds, base)


def _switchable_rows(graph: PoseGraph, tolerances: bool, before: bool) -> list[Row]:
    rows = [Row("after: optimize()", ga.optimize(graph, "switchable"))]
    if tolerances:
        for tol in (1e-5, 1e-4):
            result = ga.optimize(graph, "switchable", relative_error_tol=tol)
            rows.append(Row(f"after, LM relative tol {tol:g}", result))
    if not before:
        return rows
    tick = time.perf_counter()  # as optimize() times it: graph building included
    problem = factors.build(graph, "switchable", ga.kernel_width(graph.dim, _P))
    lm = solvers.lm_params(100, 1e-6)
    optimizer = gtsam.LevenbergMarquardtOptimizer(problem.solve, problem.initial, lm)
    values = optimizer.optimize()
    before = _result(graph, problem, "switchable", values, None, optimizer.iterations(),
                     time.perf_counter() - tick)  # fmt: skip
    return [Row("before: gtsam C++ LM", before), *rows]


def _gnc_params(problem, robust: str, lm) -> gtsam.GncLMParams:
    params = gtsam.GncLMParams(lm)
    params.setLossType(solvers._GNC_LOSS[robust])
    params.setKnownInliers(list(problem.inlier_index))
    params.setRelativeCostTol(ga.GNC_COST_TOL)
    params.setVerbosityGNC(gtsam.GncLMParams.Verbosity.SUMMARY)
    return params


def _inner_summary(log: str) -> str:
    """Inner LM iterations per GNC step from gtsam's LM SUMMARY lines ("Initial error" starts a solve)."""
    its, solves = [], 0
    for block in log.split("Initial error:")[1:]:
        lines = [ln for ln in block.splitlines() if re.match(r"\s*\d+\s+\S+\s+\S+\s+\S+\s+\d\s", ln)]
        its.append(len({int(ln.split()[0]) for ln in lines}))
        solves += len(lines)
    return f"{len(its)} LM solves, {sum(its)} LM iterations, {solves} linear solves; per step {its}"


def _gnc_cxx(graph, problem, robust: str, lm, verbose_inner: bool) -> tuple[OptimizationResult, str]:
    if verbose_inner:
        lm.setVerbosityLM("SUMMARY")
    optimizer = gtsam.GncLMOptimizer(problem.solve, problem.initial, _gnc_params(problem, robust, lm))
    optimizer.setInlierCostThresholdsAtProbability(_P)
    tick = time.perf_counter()
    with solvers._captured_stdout() as captured:
        values = optimizer.optimize()
    seconds = time.perf_counter() - tick
    log = b"".join(captured)
    weights = np.asarray(optimizer.getWeights())[list(problem.solve_loop_index)]
    result = _result(graph, problem, robust, values, weights, solvers._gnc_iterations(log), seconds)
    return result, _inner_summary(log.decode(errors="replace")) if verbose_inner else ""


def _gnc_python(graph, problem, robust: str, lm, warm: bool) -> tuple[OptimizationResult, str]:
    """gtsam 4.3's GncOptimizer loop (TLS linear schedule or GM) in Python; ``warm`` starts each
    inner LM at the previous solution. With ``warm=False`` it reproduced gtsam's GNC-TLS to the
    bit on manhattan + 100 outliers, and GNC-GM's weights to 2e-5 on intel + 100 (measured)."""
    g0, n = problem.solve, problem.solve.size()
    loop_at = {k: pos for pos, k in enumerate(problem.solve_loop_index)}
    loops = [graph.loops[pos] for pos in problem.kept]
    barc = np.array([0.5 * chi2.ppf(_P, g0.at(k).dim()) for k in range(n)])
    c = barc[list(problem.solve_loop_index)]
    inner = []

    def weighted(w: np.ndarray) -> gtsam.NonlinearFactorGraph:
        g = gtsam.NonlinearFactorGraph()
        for k in range(n):
            pos = loop_at.get(k)
            if pos is None:
                g.add(g0.at(k))
            else:
                noise = gtsam.noiseModel.Gaussian.Information(w[pos] * loops[pos].information)
                g.add(factors._factor(loops[pos], noise))
        return g

    def solve(g, start):
        optimizer = gtsam.LevenbergMarquardtOptimizer(g, start, lm)
        values = optimizer.optimize()
        inner.append(optimizer.iterations())
        return values

    tick = time.perf_counter()
    w = np.ones(len(loops))
    g = weighted(w)
    values = solve(g, problem.initial)
    prev = g.error(values)
    e0 = np.array([g0.at(k).error(problem.initial) for k in range(n)])
    if robust == "gnc":
        far = 2 * e0 - barc > 0
        mu = float(np.min(barc[far] / (2 * e0[far] - barc[far]))) if far.any() else np.inf
        mu = max(mu, 1e-6) if np.isfinite(mu) else -1.0
    else:
        mu = float(np.max(2 * e0 / barc))
    iteration = 0
    while mu > 0 and iteration < 100:  # gtsam reports the index of the step that converged
        u2 = np.array([g0.at(k).error(values) for k in problem.solve_loop_index])
        if robust == "gnc":
            with np.errstate(divide="ignore"):
                t = np.clip(np.sqrt(c * mu * (mu + 1) / u2) - mu, 0.0, 1.0)
            w = np.where(u2 >= (mu + 1) / mu * c, 0.0, np.where(u2 <= mu / (mu + 1) * c, 1.0, t))
        else:
            w = (mu * c / (u2 + mu * c)) ** 2
        g = weighted(w)
        values = solve(g, values if warm else problem.initial)
        cost = g.error(values)
        done = abs(cost - prev) / max(prev, 1e-7) < ga.GNC_COST_TOL
        done |= bool(np.all(np.abs(w - np.round(w)) <= 1e-4)) if robust == "gnc" else abs(mu - 1) < 1e-9
        if done:
            break
        mu, prev = (mu * 1.4 if robust == "gnc" else max(1.0, mu / 1.4)), cost
        iteration += 1
    result = _result(graph, problem, robust, values, w, iteration, time.perf_counter() - tick)
    return result, f"{len(inner)} LM solves, {sum(inner)} LM iterations; per step {inner}"


def _gnc_rows(graph: PoseGraph, robust: str, settings: bool) -> list[Row]:
    problem = factors.build(graph, robust, ga.kernel_width(graph.dim, _P))
    rows = [Row("optimize() (gtsam GNC, defaults)", ga.optimize(graph, robust))]
    result, inner = _gnc_cxx(graph, problem, robust, solvers.lm_params(100, 1e-6), verbose_inner=True)
    rows.append(Row("  same, inner LM summary captured", result, inner))
    if settings:
        for label, lm in (
            ("inner LM relative tol 1e-5", solvers.lm_params(100, 1e-5)),
            ("inner LM relative tol 1e-4", solvers.lm_params(100, 1e-4)),
            ("inner LM max 20 iterations", solvers.lm_params(20, 1e-6)),
        ):
            rows.append(Row(label, _gnc_cxx(graph, problem, robust, lm, verbose_inner=False)[0]))
        for warm in (False, True):
            result, inner = _gnc_python(graph, problem, robust, solvers.lm_params(100, 1e-6), warm)
            rows.append(Row(f"Python GNC loop, {'warm' if warm else 'cold'} inner starts", result, inner))
    return rows


def _print(rows: list[Row], truth: np.ndarray, is_outlier: np.ndarray) -> None:
    ref = rows[0].result
    print(f"{'':40s} {'s':>8s} {'iter':>5s} {'ATE [m]':>9s} {'acc':>5s} {'out':>4s} "
          f"{'d-dec':>5s} {'max|dw|':>8s} {'max|dT|':>8s}")  # fmt: skip
    for row in rows:
        r = row.result
        print(
            f"{row.label:40s} {r.seconds:8.2f} {r.iterations:5d} {ate_rmse(r.poses, truth):9.4f} "
            f"{int(r.loop_accepted.sum()):5d} {int(r.loop_accepted[is_outlier].sum()):4d} "
            f"{int(np.sum(r.loop_accepted != ref.loop_accepted)):5d} "
            f"{np.abs(r.loop_weights - ref.loop_weights).max():8.1e} "
            f"{np.abs(r.poses - ref.poses).max():8.1e}",
            flush=True,
        )
        if row.note:
            print(f"    {row.note}", flush=True)


def main(argv: list[str] | None = None) -> int:
    """Run one (graph, outliers, option) block; see the module docstring."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data-root", type=Path, default=None, help="data root (default $LOOPGRAPH_DATA)")
    parser.add_argument("--graph", default="intel", choices=tuple(VERTIGO_GRAPHS))
    parser.add_argument("--outliers", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--option", default="switchable", choices=("switchable", "gnc", "gnc-gm"))
    parser.add_argument("--tolerances", action="store_true", help="switchable: also looser LM tolerances")
    parser.add_argument("--no-before", action="store_true", help="switchable: skip the slow old path")
    parser.add_argument("--gnc-settings", action="store_true", help="gnc: also candidate settings")
    args = parser.parse_args(argv)
    bench = load_vertigo(args.graph, data_root(args.data_root) / "posegraphs")
    graph, is_outlier = add_outliers(bench.graph, args.outliers, "random", args.seed)
    truth = bench.truth if bench.truth is not None else ga.optimize(bench.graph, "none").poses
    print(f"{args.graph} + {args.outliers} outliers (seed {args.seed}): {len(graph)} poses, "
          f"{len(graph.loops)} loops; {args.option}", flush=True)  # fmt: skip
    if args.option == "switchable":
        rows = _switchable_rows(graph, args.tolerances, not args.no_before)
    else:
        rows = _gnc_rows(graph, args.option, args.gnc_settings)
    _print(rows, truth, is_outlier)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
