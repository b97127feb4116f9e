"""Per-frame cost of ``sphere-tsidf`` on one core: Lip6 Outdoor per word index, and a long synthetic run.

Usage: ``python scripts/bench_sphere_speed.py --out DIR [--indexes tree,cells] [--synthetic-frames 10000
--step 0.35]`` (``--synthetic-frames 0`` skips the synthetic run). OpenCV and BLAS run on one
thread. Lip6: one ``sphere-tsidf`` per nearest-word index (``codebook_index``), fed the frames
interleaved (frame k to every method before frame k + 1), so that the indexes are compared under the
same machine load; each ``observe`` call (SIFT included) and, inside it, the codebook's
``quantise`` (the word lookup and insertion) are timed by the thread's CPU time, which on a shared
machine does not count the other processes. Prints mean, first and last 10 % of the frames (the
growth). The synthetic run (default index only) prints, every 1000 frames and at the end, the mean
CPU time of the preceding 10 % of frames, the codebook size and the process's peak resident memory,
and rewrites ``DIR/speed.json`` each time (a run cut short keeps its checkpoints so far).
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

from loopgraph.frontend.atomic import atomic_write_text  # noqa: E402
from loopgraph.frontend.datasets import load_sequence  # noqa: E402
from loopgraph.frontend.methods import make_method  # noqa: E402

LIP6 = "/work/shared/data/lip6_outdoor"


class _TimedCodebook:
    """Wraps a method's codebook, adding the thread CPU time of each ``quantise`` to ``ms``."""

    def __init__(self, book) -> None:
        self.book, self.ms = book, []

    def quantise(self, descriptors):
        c0 = time.thread_time()
        out = self.book.quantise(descriptors)
        self.ms.append(1000 * (time.thread_time() - c0))
        return out

    def __len__(self) -> int:
        return len(self.book)


def _timed_observe(method, frame) -> float:
    c0 = time.thread_time()
    method.observe(frame)
    return 1000 * (time.thread_time() - c0)


def _summary(ms) -> dict:
    ms = np.asarray(ms)
    tenth = max(1, len(ms) // 10)
    first, last = float(ms[:tenth].mean()), float(ms[-tenth:].mean())
    return {"mean": float(ms.mean()), "first10": first, "last10": last, "growth": last / first}


def _max_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--indexes", default="tree,cells", help="Lip6: codebook_index values, '' skips Lip6")
    parser.add_argument("--synthetic-frames", type=int, default=10000)
    parser.add_argument("--step", type=float, default=0.35)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    result = {"load_average_start": os.getloadavg()}

    def save() -> None:
        result["load_average_now"] = os.getloadavg()
        atomic_write_text(args.out / "speed.json", json.dumps(result, indent=2) + "\n")

    indexes = [k for k in args.indexes.split(",") if k]
    if indexes:
        seq, _ = load_sequence(LIP6)
        methods = {k: make_method("sphere-tsidf", {"codebook_index": k}) for k in indexes}
        books = {k: _TimedCodebook(m._codebook) for k, m in methods.items()}
        for k, m in methods.items():
            m._codebook = books[k]
        cpu = {k: [] for k in indexes}
        for frame in seq.frames:
            for k, m in methods.items():
                cpu[k].append(_timed_observe(m, frame))
        result["lip6"] = {k: {"cpu_ms": _summary(cpu[k]), "quantise_ms": _summary(books[k].ms),
                              "words": len(books[k])} for k in indexes}
        print("lip6", json.dumps(result["lip6"]), flush=True)
        save()
        del methods, books
    if args.synthetic_frames:
        n = args.synthetic_frames
        syn, _ = load_sequence("synthetic", {"frames": n, "step": args.step})
        method = make_method("sphere-tsidf")
        checkpoints = set(range(1000, n, 1000)) | {n}
        result["synthetic"] = {"frames": n, "step": args.step, "rss_before_mb": _max_rss_mb(),
                               "checkpoints": {}}
        cpu = []
        for k, frame in enumerate(syn.frames):
            cpu.append(_timed_observe(method, frame))
            if k + 1 in checkpoints:
                tail = cpu[-max(1, (k + 1) // 10):]
                result["synthetic"]["checkpoints"][k + 1] = {
                    "cpu_ms_recent": float(np.mean(tail)), "cpu_ms_mean": float(np.mean(cpu)),
                    "words": len(method._codebook), "max_rss_mb": _max_rss_mb(), "time": time.time()}
                print("synthetic", k + 1, json.dumps(result["synthetic"]["checkpoints"][k + 1]), flush=True)
                save()
        result["synthetic"]["cpu_ms"] = _summary(cpu)
        print("synthetic", json.dumps(result["synthetic"]["cpu_ms"]), flush=True)
    save()


if __name__ == "__main__":
    main()
