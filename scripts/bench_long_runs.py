"""End-to-end ``loopgraph process`` time and memory on long synthetic runs (1k / 5k / 10k frames).

Each run is ``loopgraph.process("synthetic", method=M, dataset_options={"frames": N})`` in its own
child process (so its peak resident memory is its own), timed by stage: the front end (rendering
each frame and the method's ``observe``), the back end's solve, and the whole run. The synthetic
world drives its route lap after lap, alternately backwards, so every lap after the first
revisits every place. BLAS keeps its default threads (the run uses both cores where numpy does).
Writes ``DIR/bench_long_runs.json`` and ``DIR/bench_long_runs.md``; a finished run is cached
(``DIR/runs/M_N.json``), so an interrupted benchmark resumes. Usage::

    python scripts/bench_long_runs.py --out DIR [--frames 1000 5000 10000] [--method fs]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import platform
import resource
import sys
import time
from pathlib import Path

from loopgraph.frontend.atomic import atomic_write_text


def _one_run(method: str, frames: int, robust: str | None, queue: multiprocessing.Queue) -> None:
    import loopgraph

    start = time.perf_counter()
    result = loopgraph.process("synthetic", method=method, robust=robust, dataset_options={"frames": frames})
    seconds = time.perf_counter() - start
    m = result.metrics
    queue.put(
        {
            "method": method,
            "frames": frames,
            "robust": m["robust"],
            "seconds": seconds,
            "seconds_frontend": m["seconds_frontend"],
            "seconds_backend": m["seconds_backend"],
            "ms_per_frame_frontend": 1000.0 * m["seconds_frontend"] / frames,
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "loops_proposed": m["loops_proposed"],
            "loops_accepted": m["loops_accepted"],
            "ate_rmse_odometry": m.get("ate_rmse_odometry"),
            "ate_rmse_optimized": m.get("ate_rmse_optimized"),
            "loop_precision": m.get("loop_precision"),
            "loop_recall": m.get("loop_recall"),
        }
    )


def measure(method: str, frames: int, robust: str | None, cache: Path) -> dict:
    """One run's figures, from the cache when it is there."""
    path = cache / f"{method}_{robust or 'default'}_{frames}.json"
    if path.is_file():
        return json.loads(path.read_text())
    queue: multiprocessing.Queue = multiprocessing.get_context("spawn").Queue()
    child = multiprocessing.get_context("spawn").Process(
        target=_one_run, args=(method, frames, robust, queue)
    )
    child.start()
    row = queue.get()
    child.join()
    atomic_write_text(path, json.dumps(row, indent=2) + "\n")
    return row


def markdown(rows: list[dict], command: str) -> str:
    lines = [
        "# Long synthetic runs: end-to-end `loopgraph process`",
        "",
        f"Measured with `{command}` ({platform.machine()}, Python {platform.python_version()}, "
        "2 shared cores).",
        "Front end = rendering each frame + the method; back end = the pose-graph solve.",
        "",
        "| method | robust | frames | total [s] | front end [s] | ms/frame (front end) | back end [s] | "
        "peak RSS [MB] | loops kept / proposed | ATE odometry -> optimised [m] | precision | recall |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        precision = "—" if r["loop_precision"] is None else f"{r['loop_precision']:.3f}"
        recall = "—" if r["loop_recall"] is None else f"{r['loop_recall']:.3f}"
        lines.append(
            f"| {r['method']} | {r['robust']} | {r['frames']} | {r['seconds']:.1f} | "
            f"{r['seconds_frontend']:.1f} | "
            f"{r['ms_per_frame_frontend']:.1f} | {r['seconds_backend']:.1f} | {r['peak_rss_mb']:.0f} | "
            f"{r['loops_accepted']} / {r['loops_proposed']} | "
            f"{r['ate_rmse_odometry']:.2f} -> {r['ate_rmse_optimized']:.2f} | {precision} | {recall} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="results folder (runs cached under it)")
    parser.add_argument("--frames", type=int, nargs="+", default=[1000, 5000, 10000])
    parser.add_argument("--method", default="fs")
    parser.add_argument("--robust", default=None, help="back-end option (default: the run default)")
    args = parser.parse_args(argv)
    cache = args.out / "runs"
    cache.mkdir(parents=True, exist_ok=True)
    rows = []
    for frames in args.frames:
        row = measure(args.method, frames, args.robust, cache)
        rows.append(row)
        print(f"{frames:6d} frames: {row['seconds']:.1f} s, {row['peak_rss_mb']:.0f} MB", flush=True)
    command = "python scripts/bench_long_runs.py --out DIR --frames " + " ".join(map(str, args.frames))
    atomic_write_text(args.out / "bench_long_runs.json", json.dumps(rows, indent=2) + "\n")
    atomic_write_text(args.out / "bench_long_runs.md", markdown(rows, command))
    return 0


if __name__ == "__main__":
    sys.exit(main())
