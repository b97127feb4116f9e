"""The incremental codebook on Lip6 Outdoor: the descriptor scale, lookup time, agreement with exact search.

Usage: ``python scripts/bench_codebook.py [--frames N] [--cells 1024] [--probes 4]`` (one BLAS
thread). Prints, for OpenCV SIFT on the Lip6 frames:

1. descriptor norms and, at unit norm, the nearest-neighbour distance between the features of
   consecutive frames (where most features are the same physical points) and between unrelated
   features: the scale on which the paper's word radius 0.22 is meaningful;
2. ``quantise`` time per frame (mean, first and last 10 % of the frames), codebook size and the
   fraction of features that fall into an existing word;
3. at the end, the agreement of the inverted-file lookup with exact search on the last frames.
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

LIP6 = "/work/shared/data/lip6_outdoor"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=0, help="first N frames (0: all)")
    parser.add_argument("--cells", type=int, default=1024)
    parser.add_argument("--probes", type=int, default=4)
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
    book = IncrementalCodebook(0.22, 128, args.cells, args.probes, 8192)
    ms, hits = [], []
    for d in descriptors:
        t = time.perf_counter()
        _, new = book.quantise(d)
        ms.append(1000 * (time.perf_counter() - t))
        hits.append(1 - new.mean() if len(new) else 0.0)
    ms = np.array(ms)
    tenth = max(1, len(ms) // 10)
    print(f"quantise: {len(book)} words, mean {ms.mean():.1f} ms, first 10 % {ms[:tenth].mean():.1f} ms, "
          f"last 10 % {ms[-tenth:].mean():.1f} ms, max {ms.max():.0f} ms; "
          f"in an existing word {np.mean(hits):.4f}")
    # agreement with exact search: re-query the last frames against every stored word
    words = np.vstack([book._all.vectors[: book._all.count]] + [c.vectors[: c.count] for c in book._cell])
    ids = np.concatenate([book._all.ids[: book._all.count]] + [c.ids[: c.count] for c in book._cell])
    queries = unit_descriptors(np.vstack(descriptors[-5:]))
    queries = queries + 0.01 * np.random.default_rng(0).normal(size=queries.shape).astype(np.float32)
    queries = unit_descriptors(queries)
    got, dist = book.nearest(queries)
    exact = ids[np.argmax(queries @ words.T, axis=1)]
    print(f"inverted file vs exact nearest word (last 5 frames, jittered): agree {np.mean(got == exact):.4f}")


if __name__ == "__main__":
    main()
