"""Per-frame cost of method ``fs`` as its database grows to 10 000 frames, now and before-style.

Frames: the default synthetic world (``SyntheticConfig()``: 692 equirectangular panoramas of
128 x 512 pixels) cycled to ``--frames``, frame ``k`` showing world frame ``k % 692`` plus
Gaussian pixel noise (std ``--noise`` grey levels, rounded and clipped to uint8) drawn from
``default_rng([seed, k])``, so both runs see the same images. From the second cycle on every
query has a near-identical revisit, as a robot patrolling one route would.

"now" is ``FourierSignatureMethod`` as shipped. "before" is the same class with its database
ranking replaced, in this script only, by the pre-change path: the frame indices kept as a Python
list turned into an array per query, the eligible rows copied out by fancy indexing, the
element-wise eq. 1 distance over that copy, and a full argsort. It runs only inside the timed
blocks (elsewhere it ranks as "now", so the database it builds is the same and the run stays
short). Both record the wall time of every ``observe`` and of its ranking step.

Figures per block of ``--block`` frames ending at each of ``--marks``: mean and 95th percentile
of the per-frame milliseconds. BLAS runs on one thread (set before numpy is imported) so that
runs are comparable. Writes ``DIR/bench_fs_scaling.json`` and ``DIR/bench_fs_scaling.md``.

Usage::

    python scripts/bench_fs_scaling.py --out results/bench_fs_scaling [--frames 10000] [--no-before]
"""

from __future__ import annotations

import os

# One BLAS thread for comparable numbers (the ranking's matrix-vector product would otherwise
# fight the other process on shared cores); must precede the numpy import.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Iterator  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from loopgraph.frontend.datasets.synthetic import SyntheticConfig, generate  # noqa: E402
from loopgraph.frontend.descriptors.fourier_signature import signature_distance  # noqa: E402
from loopgraph.frontend.methods.fourier_signature import FourierSignatureMethod  # noqa: E402
from loopgraph.frontend.types import Frame  # noqa: E402

__all__ = ["cycled_frames", "TimedMethod", "BeforeStyleMethod", "run", "block_stats", "markdown", "main"]

MARKS = (1000, 2000, 5000, 10000)


def cycled_frames(base: list[Frame], n: int, noise: float, seed: int = 0) -> Iterator[Frame]:
    """``n`` frames: ``base[k % len(base)]``'s image plus seeded Gaussian noise [grey levels]."""
    for k in range(n):
        src = base[k % len(base)]
        rng = np.random.default_rng([seed, k])
        image = src.image + rng.normal(0.0, noise, src.image.shape)
        image = np.clip(np.rint(image), 0, 255).astype(np.uint8)
        yield Frame(index=k, stamp=float(k), image=image, camera=src.camera)


class TimedMethod(FourierSignatureMethod):
    """``fs`` as shipped, recording the wall time of each ranking step [s] in ``rank_seconds``."""

    def reset(self) -> None:
        super().reset()
        self.rank_seconds: list[float] = []

    def _rank(self, magnitudes, sq_norm, index):
        t0 = time.perf_counter()
        out = self._rank_now(magnitudes, sq_norm, index)
        self.rank_seconds.append(time.perf_counter() - t0)
        return out

    def _rank_now(self, magnitudes, sq_norm, index):
        return FourierSignatureMethod._rank(self, magnitudes, sq_norm, index)


class BeforeStyleMethod(TimedMethod):
    """``fs`` with the pre-change ranking while ``active`` (see the module docstring)."""

    active = False

    def reset(self) -> None:
        super().reset()
        self._index_list: list[int] = []

    def _store(self, index, signature, magnitudes, sq_norm) -> None:
        super()._store(index, signature, magnitudes, sq_norm)
        self._index_list.append(index)

    def _rank_now(self, magnitudes, sq_norm, index):
        if not self.active:
            return super()._rank_now(magnitudes, sq_norm, index)
        c = self.config
        eligible = np.flatnonzero(np.asarray(self._index_list, dtype=int) <= index - c.exclusion_window)
        if not len(eligible):
            return eligible, np.empty(0), np.empty(0)
        distances = signature_distance(magnitudes, self._magnitudes[eligible])
        scores = np.clip(1.0 - distances**2 / 2.0, 0.0, 1.0)
        order = np.argsort(-scores, kind="stable")[: c.candidates]
        return eligible[order], distances[order], scores[order]


def run(method: TimedMethod, frames: Iterator[Frame], blocks: list[range]) -> dict[str, np.ndarray]:
    """Observe every frame; ``observe_ms`` and ``rank_ms`` per frame, shape (N,) each [ms].

    A ``BeforeStyleMethod`` is switched to its old ranking for the frames inside ``blocks``.
    """
    observe, accepted = [], 0
    for frame in frames:
        if isinstance(method, BeforeStyleMethod):
            method.active = any(frame.index in b for b in blocks)
        t0 = time.perf_counter()
        detection = method.observe(frame)
        observe.append(time.perf_counter() - t0)
        accepted += len(detection.accepted)
    return {
        "observe_ms": 1e3 * np.asarray(observe),
        "rank_ms": 1e3 * np.asarray(method.rank_seconds),
        "accepted": accepted,
    }


def block_stats(ms: np.ndarray, block: range) -> dict[str, float]:
    """Mean and 95th percentile [ms] of the frames in ``block``."""
    values = ms[block.start : block.stop]
    return {"mean_ms": float(values.mean()), "p95_ms": float(np.percentile(values, 95))}


def markdown(result: dict) -> str:
    """The result as a markdown table, one row per mark."""
    has_before = "before" in result["blocks"][0]
    head = "| frames observed (block end) | now: observe mean | p95 | now: ranking mean | p95 |"
    rule = "|---:|---:|---:|---:|---:|"
    if has_before:
        head += " before: observe mean | p95 | before: ranking mean | p95 |"
        rule += "---:|---:|---:|---:|"
    lines = [
        f"Method fs, ms per frame over the {result['block']} frames ending at each mark; "
        f"{result['frames_source']}; one BLAS thread.",
        "",
        head,
        rule,
    ]
    for b in result["blocks"]:
        row = f"| {b['mark']} | " + " | ".join(
            f"{b['now'][k][s]:.2f}" for k in ("observe", "rank") for s in ("mean_ms", "p95_ms")
        )
        if has_before:
            row += " | " + " | ".join(
                f"{b['before'][k][s]:.2f}" for k in ("observe", "rank") for s in ("mean_ms", "p95_ms")
            )
        lines.append(row + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--frames", type=int, default=MARKS[-1])
    parser.add_argument("--marks", type=int, nargs="+", default=list(MARKS))
    parser.add_argument("--block", type=int, default=200, help="frames per timed block")
    parser.add_argument("--noise", type=float, default=2.0, help="pixel noise std [grey levels]")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-before", action="store_true", help="skip the before-style run")
    args = parser.parse_args(argv)
    marks = [m for m in args.marks if m <= args.frames]
    blocks = [range(max(0, m - args.block), m) for m in marks]
    base = list(generate(SyntheticConfig()).frames)
    source = (
        f"synthetic world ({len(base)} frames, {base[0].image.shape[0]}x{base[0].image.shape[1]}) cycled "
        f"with Gaussian pixel noise std {args.noise:g}, seed {args.seed}"
    )
    runs = {"now": TimedMethod()}
    if not args.no_before:
        runs["before"] = BeforeStyleMethod()
    timings = {}
    for name, method in runs.items():
        timings[name] = run(method, cycled_frames(base, args.frames, args.noise, args.seed), blocks)
        print(f"{name}: {args.frames} frames, {timings[name]['accepted']} loops accepted", file=sys.stderr)
        method.reset()  # frees the database before the next run
    result = {
        "frames": args.frames,
        "frames_source": source,
        "block": args.block,
        "blas_threads": 1,
        "numpy": np.__version__,
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "accepted": {name: int(t["accepted"]) for name, t in timings.items()},
        "blocks": [
            {
                "mark": m,
                **{
                    name: {
                        "observe": block_stats(t["observe_ms"], b),
                        "rank": block_stats(t["rank_ms"], b),
                    }
                    for name, t in timings.items()
                },
            }
            for m, b in zip(marks, blocks, strict=True)
        ],
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_fs_scaling.json").write_text(json.dumps(result, indent=2) + "\n")
    table = markdown(result)
    (args.out / "bench_fs_scaling.md").write_text(table)
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
