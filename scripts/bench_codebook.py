"""The incremental codebook on Lip6 Outdoor: descriptor scale, lookup time and exactness of the word indexes.

Usage: ``python scripts/bench_codebook.py [--frames N] [--every 100] [--indexes tree,cells]`` (one
BLAS thread). For OpenCV SIFT on the Lip6 frames, prints:

1. descriptor norms and, at unit norm, the nearest-neighbour distance between the features of
   consecutive frames (where most features are the same physical points) and between unrelated
   features: the scale on which the paper's word radius 0.22 is meaningful;
2. per index (``tree``: ``WordTree`` with the ``sphere-tsidf`` defaults; ``cells``: ``CellIndex``,
   1024 cells, 4 probes), ``quantise`` over the frames in order: thread CPU time per frame (mean,
   first and last 10 %), codebook size, fraction of features falling into an existing word;
3. every ``--every`` frames, before the frame is quantised, its descriptors queried against the
   index and against all stored words exactly: of the features whose exact nearest word lies
   within 0.22, the fraction for which the index returns a word within 0.22 (``found``: the
   codebook's decision is right) and the fraction for which it returns that very word (``same``).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from loopgraph.frontend.bow.codebook import IncrementalCodebook, unit_descriptors  # noqa: E402
from loopgraph.frontend.datasets import load_sequence  # noqa: E402
from loopgraph.frontend.methods.sphere_tsidf import SphereTsidfConfig, word_index  # noqa: E402

LIP6 = "/work/shared/data/lip6_outdoor"
RADIUS = 0.22


def _stored(index) -> tuple[np.ndarray, np.ndarray]:
    """Every stored ``(vectors, ids)`` of an index's buckets."""
    rows = [b.rows() for b in index.buckets if b is not None and b.count]
    return np.vstack([v for v, _ in rows]), np.concatenate([i for _, i in rows])


def _exactness(book: IncrementalCodebook, queries: np.ndarray) -> dict:
    vectors, ids = _stored(book.index)
    sim = queries @ vectors.T
    j = sim.argmax(axis=1)
    exact_id = ids[j]
    exact_dist = np.sqrt(np.maximum(2 - 2 * sim[np.arange(len(queries)), j].astype(np.float64), 0))
    got, dist = book.nearest(queries)
    has = exact_dist <= RADIUS
    return {"words": len(book), "with_word": int(has.sum()),
            "found": float(np.mean(dist[has] <= RADIUS)) if has.any() else float("nan"),
            "same": float(np.mean(got[has] == exact_id[has])) if has.any() else float("nan")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=0, help="first N frames (0: all)")
    parser.add_argument("--every", type=int, default=100, help="exactness check every N frames")
    parser.add_argument("--indexes", default="tree,cells")
    args = parser.parse_args()
    cv2.setNumThreads(1)
    seq, _ = load_sequence(LIP6)
    frames = seq.frames if not args.frames else [seq.frames[i] for i in range(args.frames)]
    sift = cv2.SIFT_create()
    descriptors = []
    for frame in frames:
        _, d = sift.detectAndCompute(cv2.cvtColor(frame.image, cv2.COLOR_RGB2GRAY), None)
        descriptors.append(d if d is not None else np.zeros((0, 128), np.float32))
    norms = np.linalg.norm(np.vstack(descriptors[:50]), axis=1)
    print(f"SIFT descriptor norm: median {np.median(norms):.1f}, 1-99 % {np.percentile(norms, [1, 99])}")
    a, b = unit_descriptors(descriptors[0]), unit_descriptors(descriptors[1])
    nn = np.sqrt(np.maximum(2 - 2 * (a @ b.T).max(axis=1), 0))
    far = unit_descriptors(descriptors[len(descriptors) // 3])
    unrelated = np.sqrt(np.maximum(2 - 2 * (a @ far.T), 0))
    print(f"unit norm, frames 0-1 nearest neighbour: quantiles 10/25/50 % {np.percentile(nn, [10, 25, 50])}, "
          f"within 0.22: {np.mean(nn < 0.22):.3f}; unrelated pairs median {np.median(unrelated):.2f}")
    for kind in args.indexes.split(","):
        config = SphereTsidfConfig(codebook_index=kind)
        book = IncrementalCodebook(RADIUS, word_index(config))
        ms, hits, checks = [], [], []
        for k, d in enumerate(descriptors):
            if k and k % args.every == 0:
                checks.append((k, _exactness(book, unit_descriptors(d))))
            t = time.thread_time()
            _, new = book.quantise(d)
            ms.append(1000 * (time.thread_time() - t))
            hits.append(1 - new.mean() if len(new) else 0.0)
        ms = np.array(ms)
        tenth = max(1, len(ms) // 10)
        print(f"[{kind}] quantise CPU: {len(book)} words, mean {ms.mean():.1f} ms, first 10 % "
              f"{ms[:tenth].mean():.1f} ms, last 10 % {ms[-tenth:].mean():.1f} ms, max {ms.max():.0f} ms; "
              f"in an existing word {np.mean(hits):.4f}", flush=True)
        for k, c in checks:
            print(f"[{kind}] frame {k}: {c['words']} words, {c['with_word']} features with a word within "
                  f"0.22, found {c['found']:.4f}, same word {c['same']:.4f}", flush=True)
        found = np.mean([c["found"] for _, c in checks]) if checks else float("nan")
        print(f"[{kind}] mean found {found:.4f}", flush=True)


if __name__ == "__main__":
    main()
