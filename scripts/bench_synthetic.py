"""Benchmark the synthetic world: frames rendered per second.

Times the world build (textures, once per seed), panoramas alone, laser scans alone and whole
frames (panorama, scan, noise, poses) over the first N frames of the default route, prints the
figures and writes them as JSON. Run from the repository root with ``PYTHONPATH=.`` (or with
the project installed)::

    python scripts/bench_synthetic.py --frames 200 --out bench_synthetic.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

from loopgraph.frontend.atomic import atomic_write_text
from loopgraph.frontend.datasets import synthetic
from loopgraph.frontend.datasets.synthetic_plan import route_capacity

__all__ = ["main", "run_benchmark"]


def _rate(count: int, seconds: float) -> float:
    return count / seconds if seconds > 0 else float("inf")


def run_benchmark(frames: int = 200, seed: int = 0) -> dict:
    """Render the first ``frames`` frames of the default world and time each part.

    The world cache is cleared first so that the build is timed too.

    Returns
    -------
    dict
        ``world_build_seconds`` and, for ``panorama``, ``scan`` and ``frame``, the seconds taken
        and the frames per second (``*_fps``), plus the machine and settings.
    """
    synthetic.synthetic_world.cache_clear()
    config = synthetic.SyntheticConfig(seed=seed, frames=min(frames, route_capacity(0.35)))
    n = config.frames
    start = time.perf_counter()
    synthetic.synthetic_world(seed)
    build = time.perf_counter() - start
    poses = synthetic.route_poses(config)
    stamps = [k * synthetic.FRAME_PERIOD for k in range(n)]
    timings = {}
    for name, render in (("panorama", synthetic.render_panorama), ("scan", synthetic.render_scan)):
        start = time.perf_counter()
        for pose, stamp in zip(poses, stamps, strict=True):
            render(config, pose, stamp)
        timings[name] = time.perf_counter() - start
    frames_seq = synthetic.generate(config).frames
    start = time.perf_counter()
    for k in range(n):
        frames_seq[k]
    timings["frame"] = time.perf_counter() - start
    figures = {"frames": n, "seed": seed, "panorama_size": [config.panorama_width, config.panorama_height],
               "beams": config.beams, "world_build_seconds": build}
    for name, seconds in timings.items():
        figures[f"{name}_seconds"] = seconds
        figures[f"{name}_fps"] = _rate(n, seconds)
    route = route_capacity(config.step)
    figures["default_route_frames"] = route
    figures["default_route_seconds_estimate"] = route / figures["frame_fps"]
    figures["machine"] = {"python": platform.python_version(), "cpus": os.cpu_count(),
                          "platform": platform.platform()}
    return figures


def main(argv: list[str] | None = None) -> int:
    """Command-line entry: ``--frames N`` (200), ``--seed S`` (0), ``--out PATH`` (bench_synthetic.json)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200, help="frames to render (default 200)")
    parser.add_argument("--seed", type=int, default=0, help="world seed (default 0)")
    parser.add_argument("--out", type=Path, default=Path("bench_synthetic.json"), help="JSON output file")
    args = parser.parse_args(argv)
    if args.frames < 1:
        parser.error("--frames must be >= 1")
    figures = run_benchmark(args.frames, args.seed)
    atomic_write_text(args.out, json.dumps(figures, indent=2) + "\n")
    print(f"world build          {figures['world_build_seconds']:8.3f} s")
    for name in ("panorama", "scan", "frame"):
        print(f"{name:20s} {figures[name + '_fps']:8.1f} frames/s  ({figures[name + '_seconds']:.3f} s)")
    print(f"whole default route  {figures['default_route_seconds_estimate']:8.1f} s "
          f"({figures['default_route_frames']} frames, estimated)")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
