"""``loopgraph sweep`` speed-up: a 12-cell sweep serial vs 2 Dask workers, and the overhead per cell.

Runs, side by side in one process (the machine's load is noted before and after):

1. the 12-cell sweep (``process`` on the synthetic world, ``--frames`` frames, seeds 0-11: CPU-bound
   cells of one size) in this process (``serial``), on a 2-worker ``LocalCluster`` started and
   warmed beforehand (``dask, warm``: the speed-up of the cells themselves), through
   ``run_sweep(workers=2)`` as the command runs it (``dask, cold``: cluster start-up and the
   workers' first imports included) and serially again (how much the machine's load drifted);
2. the same 12 cells as the command runs them, each in a fresh process (``loopgraph sweep
   --serial`` against ``--workers 2``: Python's start, the imports, the expansion and, for the
   workers, the cluster's start included);
3. 12 cells of unequal sizes (``process``, ``dataset.frames`` 40 to 260 in the spec's order, the
   longest last) on the warm cluster in the spec's order and longest first (the expected times
   from the serial run's records, ``run_sweep(history=...)``), beside serial: the tail a long
   cell left to the end leaves;
4. ``--trivial`` cells that cost almost nothing (``optimize`` of a 20-node pose graph): the time per
   cell that is not the cell's own work, serial and on the warm cluster. On the cluster that is
   ``(wall x workers - sum of cell times) / cells``: scheduling, transfer, the record's folder.

Every run writes into a fresh folder under ``--out`` (reports off: execution only). Writes the
page to ``--doc`` (default ``OUT/bench_sweep.md``; ``docs/benchmarks/sweep.md`` keeps the runs
worth keeping, edited by hand). Usage::

    python scripts/bench_sweep.py --out /tmp/bench_sweep [--frames 150] [--trivial 24]
"""

from __future__ import annotations

import os

# One BLAS thread everywhere, as the figures say (must precede the numpy import).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import logging  # noqa: E402
import platform  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from loopgraph.eval.sweep import read_spec, run_sweep  # noqa: E402
from loopgraph.eval.sweep.runner import local_cluster  # noqa: E402
from loopgraph.frontend.atomic import atomic_write_text  # noqa: E402

WORKERS = 2


def _load() -> str:
    return " / ".join(f"{x:.2f}" for x in os.getloadavg())


def _warm() -> None:
    """Import what a cell needs, so that no timed run pays the first imports (cold aside)."""
    import cv2  # noqa: F401

    import loopgraph.backend.gtsam_adapter  # noqa: F401
    import loopgraph.eval.api  # noqa: F401
    import loopgraph.eval.sweep.jobs  # noqa: F401


def _autogroup() -> str:
    try:
        return Path("/proc/sys/kernel/sched_autogroup_enabled").read_text().strip()
    except OSError:
        return "n/a"


def _chain_g2o(nodes: int = 20) -> str:
    """A small 2D pose graph: a square-ish chain and one loop (solves in milliseconds)."""
    lines = [f"VERTEX_SE2 {i} {i * 0.5:.3f} 0 0" for i in range(nodes)]
    info = "100 0 0 100 0 400"
    lines += [f"EDGE_SE2 {i} {i + 1} 0.5 0 0 {info}" for i in range(nodes - 1)]
    lines.append(f"EDGE_SE2 0 {nodes - 1} {0.5 * (nodes - 1):.3f} 0 0 {info}")
    return "\n".join(lines) + "\n"


def _cpu_seconds() -> float:
    """CPU time [s] this process has used (every thread)."""
    import psutil  # a dependency of distributed

    times = psutil.Process().cpu_times()
    return times.user + times.system


def _command(spec: Path, out: Path, *how: str) -> float:
    """Wall time [s] of ``loopgraph sweep SPEC --out OUT HOW...`` in a fresh process."""
    shutil.rmtree(out, ignore_errors=True)
    command = [sys.executable, "-m", "loopgraph.eval.cli", "sweep", str(spec), "--out", str(out), *how]
    start = time.perf_counter()
    subprocess.run([*command, "--no-progress"], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def _tail(records: list[dict], wall: float) -> float:
    """Core-seconds the workers sat idle [s]: ``wall x workers - sum of cell times``."""
    return wall * WORKERS - sum(r["cell_seconds"] for r in records)


def _timed(spec, out: Path, client=None, **how) -> tuple[float, float, list[dict]]:
    """Wall time [s], CPU time [s] of the processes that ran the cells, and the records."""
    shutil.rmtree(out, ignore_errors=True)
    used = (lambda: sum(client.run(_cpu_seconds).values())) if client is not None else _cpu_seconds
    start, cpu = time.perf_counter(), used()
    result = run_sweep(spec, out, report=False, **how)
    wall, cpu = time.perf_counter() - start, used() - cpu
    bad = [r for r in result.records if r["status"] != "ok"]
    if bad:
        raise SystemExit(f"bench_sweep: {len(bad)} cells failed, first: {bad[0]['error']}")
    return wall, cpu, result.records


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="scratch folder for the sweeps")
    parser.add_argument("--frames", type=int, default=150, help="synthetic frames per cell")
    parser.add_argument("--trivial", type=int, default=24, help="number of trivial cells")
    parser.add_argument("--doc", type=Path, default=None, help="markdown page (default OUT/bench_sweep.md)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    logging.getLogger("distributed").setLevel(logging.ERROR)
    args.out.mkdir(parents=True, exist_ok=True)
    cpu_spec = args.out / "cpu.toml"
    cpu_spec.write_text(
        f'[sweep]\nkind = "process"\nmethods = ["fs"]\nseeds = {list(range(12))}\n'
        f"[dataset]\nframes = {args.frames}\n"
    )
    (args.out / "chain.g2o").write_text(_chain_g2o())
    trivial_spec = args.out / "trivial.toml"
    trivial_spec.write_text(
        '[sweep]\nkind = "optimize"\ndatasets = ["chain.g2o"]\nmethods = ["none"]\n[sweep.grid]\n'
        f'"backend.max_iterations" = {list(range(1, args.trivial + 1))}\n'
    )
    unequal_spec = args.out / "unequal.toml"
    unequal_spec.write_text(
        '[sweep]\nkind = "process"\nmethods = ["fs"]\nseeds = [0]\n[sweep.grid]\n'
        f'"dataset.frames" = {list(range(40, 261, 20))}\n'
    )
    cpu, trivial, unequal = read_spec(cpu_spec), read_spec(trivial_spec), read_spec(unequal_spec)
    load_before = _load()
    _warm()

    from distributed import Client

    start = time.perf_counter()
    cluster = local_cluster(WORKERS)
    client = Client(cluster)
    client.run(_warm)
    cluster_start = time.perf_counter() - start
    try:
        address = cluster.scheduler_address
        serial_wall, serial_cpu, serial_records = _timed(cpu, args.out / "serial", serial=True)
        warm_wall, warm_cpu, warm_records = _timed(cpu, args.out / "warm", client, scheduler=address)
        cold_wall, _, _ = _timed(cpu, args.out / "cold", workers=WORKERS)
        again_wall, again_cpu, _ = _timed(cpu, args.out / "serial_again", serial=True)
        u_serial_wall, _, u_serial = _timed(unequal, args.out / "u_serial", serial=True)
        nothing = args.out / "no_history"
        u_spec_wall, _, u_spec = _timed(
            unequal, args.out / "u_spec", client, scheduler=address, history=nothing
        )
        u_long_wall, _, u_long = _timed(
            unequal, args.out / "u_long", client, scheduler=address, history=args.out / "u_serial"
        )
        t_serial_wall, _, t_serial = _timed(trivial, args.out / "t_serial", serial=True)
        t_warm_wall, _, t_warm = _timed(trivial, args.out / "t_warm", client, scheduler=address)
        t_child_wall, _, _ = _timed(trivial, args.out / "t_child", serial=True, time_limit=600.0)
    finally:
        client.close()
        cluster.close()
    command_serial = _command(cpu_spec, args.out / "c_serial", "--serial")
    command_dask = _command(cpu_spec, args.out / "c_dask", "--workers", str(WORKERS))
    load_after = _load()
    cells = len(serial_records)
    busy_serial = sum(r["cell_seconds"] for r in serial_records)
    busy_warm = sum(r["cell_seconds"] for r in warm_records)
    overhead_serial = (t_serial_wall - sum(r["cell_seconds"] for r in t_serial)) / len(t_serial)
    overhead_warm = (t_warm_wall * WORKERS - sum(r["cell_seconds"] for r in t_warm)) / len(t_warm)
    command = f"python scripts/bench_sweep.py --out DIR --frames {args.frames} --trivial {args.trivial}"
    lines = [
        "# `loopgraph sweep`: serial vs 2 Dask workers",
        "",
        f"Measured with `{command}` ({platform.machine()}, Python {platform.python_version()}, "
        f"{os.cpu_count()} cores shared with other jobs, one BLAS thread per process). Load average "
        f"(1 / 5 / 15 min) before: {load_before}; after: {load_after}. Timings are noisy on a shared "
        "machine: the runs below ran one after the other in one process.",
        "",
        f"## {cells} CPU-bound cells (`process`, synthetic world, {args.frames} frames, seeds 0-{cells - 1})",
        "",
        "| run | wall [s] | speed-up vs serial | sum of cell times [s] | CPU [s] | cores used (CPU / wall) |",
        "|---|---:|---:|---:|---:|---:|",
        f"| serial (`--serial`) | {serial_wall:.1f} | 1.00 | {busy_serial:.1f} | {serial_cpu:.1f} | "
        f"{serial_cpu / serial_wall:.2f} |",
        f"| 2 workers, warm cluster | {warm_wall:.1f} | {serial_wall / warm_wall:.2f} | {busy_warm:.1f} | "
        f"{warm_cpu:.1f} | {warm_cpu / warm_wall:.2f} |",
        f"| 2 workers, cold (`--workers 2`: cluster start included) | {cold_wall:.1f} | "
        f"{serial_wall / cold_wall:.2f} | | | |",
        f"| serial again (the load may have changed) | {again_wall:.1f} | {serial_wall / again_wall:.2f} | | "
        f"{again_cpu:.1f} | {again_cpu / again_wall:.2f} |",
        f"| `loopgraph sweep --serial` (a fresh process) | {command_serial:.1f} | 1.00 | | | |",
        f"| `loopgraph sweep --workers 2` (a fresh process) | {command_dask:.1f} | "
        f"{command_serial / command_dask:.2f} | | | |",
        "",
        "CPU: the CPU time of the processes that ran the cells (serial: this process; warm cluster: "
        "the two workers), so `cores used` is how many cores the cells got on average. "
        f"Starting the warm 2-worker `LocalCluster` and importing the cell code on it took "
        f"{cluster_start:.1f} s.",
        "",
        f"The cells need {serial_cpu / cells:.2f} CPU-s each in this process and "
        f"{warm_cpu / cells:.2f} CPU-s each on the workers (the work Dask adds is the difference). "
        "The speed-up the cores allowed, `serial wall / warm wall`, is bounded by the cores the run "
        "was given: this kernel shares the CPU between sessions first (CFS autogroup, "
        "`/proc/sys/kernel/sched_autogroup_enabled` = "
        f"{_autogroup()}), so on a machine kept busy by other sessions a second worker process "
        "of the same session does not get a second core's worth of time. With each worker on its "
        "own core the wall time is the CPU time per cell x cells / workers: "
        f"{warm_cpu / cells * cells / WORKERS:.1f} s against {serial_cpu:.1f} s serial, a speed-up of "
        f"{serial_cpu / (warm_cpu / WORKERS):.2f} (derived from the CPU times, not measured).",
        "",
        f"## {len(u_serial)} cells of unequal sizes (`process`, 40 to 260 frames, the longest last)",
        "",
        "| run | wall [s] | speed-up vs serial | idle core-seconds (wall x 2 - sum of cell times) [s] |",
        "|---|---:|---:|---:|",
        f"| serial | {u_serial_wall:.1f} | 1.00 | |",
        f"| 2 workers, warm, the spec's order | {u_spec_wall:.1f} | {u_serial_wall / u_spec_wall:.2f} | "
        f"{_tail(u_spec, u_spec_wall):.1f} |",
        f"| 2 workers, warm, longest first (times of the serial run) | {u_long_wall:.1f} | "
        f"{u_serial_wall / u_long_wall:.2f} | {_tail(u_long, u_long_wall):.1f} |",
        "",
        f"## Overhead per cell ({len(t_serial)} trivial cells: `optimize` of a 20-node graph)",
        "",
        "| run | wall [s] | per cell [ms] | not the cell's own work, per cell [ms] |",
        "|---|---:|---:|---:|",
        f"| serial | {t_serial_wall:.2f} | {1e3 * t_serial_wall / len(t_serial):.0f} | "
        f"{1e3 * overhead_serial:.0f} |",
        f"| 2 workers, warm cluster | {t_warm_wall:.2f} | {1e3 * t_warm_wall / len(t_warm):.0f} | "
        f"{1e3 * overhead_warm:.0f} |",
        f"| serial, `time_limit` set (a child process per cell) | {t_child_wall:.2f} | "
        f"{1e3 * t_child_wall / len(t_serial):.0f} | "
        f"{1e3 * (t_child_wall - t_serial_wall) / len(t_serial):.0f} more than serial |",
        "",
        "On the cluster the overhead is `(wall x workers - sum of cell times) / cells`: submitting, "
        "scheduling, sending the cell and its record, the driver's bookkeeping. A cell's own time "
        "(`cell_seconds`) includes writing its run folder and record.",
        "",
        "## Notes",
        "",
        "- Dask's nanny starts its workers with `MALLOC_TRIM_THRESHOLD_=65536`. With it a 40-frame "
        "`process` cell took 0.63 CPU-s in a worker against 0.41 CPU-s in a plain process (the same "
        "in a plain child process started with that variable), so the sweep's local cluster "
        "(`eval.sweep.runner.local_cluster`) starts its workers with the BLAS settings only. "
        "Workers started with `dask worker` get Dask's default unless started with "
        "`DASK_CONFIG=scripts/sweeps/dask` (README), whose configuration drops the variable "
        "(checked: such a worker's environment has no `MALLOC_TRIM_THRESHOLD_`).",
        "- The local cluster starts in a background thread while the driver expands the spec, and "
        "its workers import the cell code as they start (`eval.sweep.preload`), so a worker's "
        "first cell does not pay those imports. The cells are submitted longest expected first "
        "(Dask priorities; expected times from earlier records of the same axes).",
        "- A cell with a time limit runs in a child process of the worker (`python -m "
        "loopgraph.eval.sweep.execute`), killed at the limit; the last row above is what the "
        "child's start and imports cost per cell. The CPU-bound runs have no limit.",
        "",
    ]
    doc = args.doc or args.out / "bench_sweep.md"
    doc.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(doc, "\n".join(lines))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
