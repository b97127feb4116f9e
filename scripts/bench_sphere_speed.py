"""Per-frame cost of ``sphere-tsidf`` on one core: Lip6 Outdoor and a long synthetic run.

Usage: ``python scripts/bench_sphere_speed.py --out DIR [--synthetic-frames 2420 --step 0.1]``.
OpenCV and BLAS run on one thread. Each ``observe`` call (SIFT included) is timed twice: wall
clock and the thread's CPU time; on a shared machine the CPU time is the figure that does not
depend on the other processes. Writes ``DIR/speed.json`` and prints a summary: mean, first and
last 10 % of the frames (the growth), and at checkpoints of the synthetic run the mean over the
preceding 10 % of frames, the codebook size and the process's peak resident memory.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from loopgraph.frontend.datasets import load_sequence  # noqa: E402
from loopgraph.frontend.methods import make_method  # noqa: E402

LIP6 = "/work/shared/data/lip6_outdoor"


def _timed_run(frames, method, checkpoints=()):
    wall, cpu, marks = [], [], {}
    for k, frame in enumerate(frames):
        w0, c0 = time.perf_counter(), time.thread_time()
        method.observe(frame)
        cpu.append(1000 * (time.thread_time() - c0))
        wall.append(1000 * (time.perf_counter() - w0))
        if k + 1 in checkpoints:
            tail = cpu[-max(1, (k + 1) // 10):]
            marks[k + 1] = {"cpu_ms_recent": float(np.mean(tail)), "words": len(method._codebook),
                            "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    return np.array(wall), np.array(cpu), marks


def _summary(ms: np.ndarray) -> dict:
    tenth = max(1, len(ms) // 10)
    first, last = float(ms[:tenth].mean()), float(ms[-tenth:].mean())
    return {"mean": float(ms.mean()), "first10": first, "last10": last, "growth": last / first}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--synthetic-frames", type=int, default=2420)
    parser.add_argument("--step", type=float, default=0.1)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    result = {"load_average_start": os.getloadavg()}
    seq, _ = load_sequence(LIP6)
    wall, cpu, _ = _timed_run(list(seq.frames), make_method("sphere-tsidf"))
    result["lip6"] = {"wall_ms": _summary(wall), "cpu_ms": _summary(cpu)}
    print("lip6", json.dumps(result["lip6"]), flush=True)
    if args.synthetic_frames:
        syn, _ = load_sequence("synthetic", {"frames": args.synthetic_frames, "step": args.step})
        n = args.synthetic_frames
        checkpoints = sorted({min(n, c) for c in (1000, 2000, 5000, 10000, n)})
        wall, cpu, marks = _timed_run(syn.frames, make_method("sphere-tsidf"), checkpoints)
        result["synthetic"] = {"frames": n, "step": args.step, "wall_ms": _summary(wall),
                               "cpu_ms": _summary(cpu), "checkpoints": marks}
        print("synthetic", json.dumps(result["synthetic"]), flush=True)
    result["load_average_end"] = os.getloadavg()
    (args.out / "speed.json").write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
