"""Benchmark the dataset parsers on the real data: CARMEN text, Lip6 images, loop-truth .mat files.

- CARMEN: the largest log (Intel) is gunzipped into memory once; ``parse_carmen_text`` is timed on
  that text and reported as uncompressed MB/s (best of ``--repeat``), beside ``read_carmen`` on
  the ``.gz`` file (gunzip included) and a like-for-like baseline: ``numpy.loadtxt`` on only the
  numeric fields of the FLASER lines (tag and host name removed beforehand, not timed), in MB/s
  of the text it parses. The baseline does no validation, no ODOM / PARAM handling and no error
  reporting, so it bounds what a pure-numpy parse of the scans costs.
- Images: listing the Lip6 folder (natural sort) and decoding every frame through the lazy
  ``Sequence`` (frames/s).
- ``.mat``: ``read_loop_matrix`` time per ground-truth file (load + orientation check).
- g2o: ``read_g2o`` on the largest 2D graph (Manhattan) and on 3D graphs from the gtsam wheel
  (``pose3example-grid``, and ``sphere2500`` rewritten as ``EDGE_SE3:QUAT`` with vertices chained
  from its odometry edges into a temporary file), beside ``numpy.loadtxt`` on the numeric columns
  of the EDGE lines only (tag removed beforehand, not timed).
- Trajectories: ``read_tum`` on the largest TUM file (``duplicates="last"``: fr2/desk repeats a
  stamp) and ``read_kitti`` on the largest KITTI file, each beside ``numpy.loadtxt`` on the file.

Usage: ``python scripts/bench_parsers.py [--data ROOT] [--out bench_parsers.json] [--repeat 3]``.
The data root defaults to ``$LOOPGRAPH_DATA``, else ``../shared/data`` beside the repository.
"""

from __future__ import annotations

import argparse
import gzip
import io
import json
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from loopgraph.backend.g2o import read_g2o
from loopgraph.eval.trajectory_io import read_kitti, read_tum
from loopgraph.frontend.datasets.carmen import parse_carmen_text, read_carmen
from loopgraph.frontend.datasets.data_root import data_root
from loopgraph.frontend.datasets.images import list_images, read_image_folder
from loopgraph.frontend.datasets.loop_truth import read_loop_matrix

__all__ = [
    "bench_carmen",
    "bench_g2o",
    "bench_images",
    "bench_mat",
    "bench_trajectory",
    "best_time",
    "gtsam_3d_graphs",
    "main",
]


def best_time(function: Callable[[], object], repeat: int) -> float:
    """Smallest wall time of ``repeat`` calls [s]."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times)


def _flaser_numeric_text(text: str) -> str:
    """The numeric fields of every FLASER line (tag and host dropped), one line per scan."""
    rows = []
    for line in text.splitlines():
        if line.startswith("FLASER"):
            head, _host, logger = line.rsplit(None, 2)
            rows.append(f"{head[len('FLASER') :].strip()} {logger}")
    return "\n".join(rows)


def bench_carmen(path: Path, repeat: int) -> dict:
    """Parse speed of one CARMEN log: ours in memory and from file, and the loadtxt baseline."""
    text = gzip.decompress(path.read_bytes()).decode("latin-1")
    size = len(text.encode("latin-1"))
    numeric = _flaser_numeric_text(text)
    parse_s = best_time(lambda: parse_carmen_text(text, path), repeat)
    read_s = best_time(lambda: read_carmen(path), repeat)
    baseline_s = best_time(lambda: np.loadtxt(io.StringIO(numeric), ndmin=2), repeat)
    return {
        "file": str(path),
        "uncompressed_mb": size / 1e6,
        "parse_s": parse_s,
        "parse_mb_s": size / 1e6 / parse_s,
        "read_carmen_s": read_s,
        "read_carmen_mb_s": size / 1e6 / read_s,
        "baseline_input_mb": len(numeric) / 1e6,
        "baseline_loadtxt_s": baseline_s,
        "baseline_loadtxt_mb_s": len(numeric) / 1e6 / baseline_s,
    }


def bench_images(folder: Path, repeat: int) -> dict:
    """Listing time and full-sequence decode rate of an image folder."""
    list_s = best_time(lambda: list_images(folder), repeat)
    sequence = read_image_folder(folder)
    decode_s = best_time(lambda: [frame.image.shape for frame in sequence.frames], repeat)
    return {
        "folder": str(folder),
        "frames": len(sequence),
        "list_s": list_s,
        "decode_s": decode_s,
        "decode_frames_s": len(sequence) / decode_s,
    }


def bench_mat(files: list[Path], repeat: int) -> list[dict]:
    """``read_loop_matrix`` time per file."""
    out = []
    for path in files:
        shape = read_loop_matrix(path).shape
        out.append(
            {
                "file": str(path),
                "shape": list(shape),
                "load_s": best_time(lambda p=path: read_loop_matrix(p), repeat),
            }
        )
    return out


def _edge_numeric_text(text: str) -> str:
    """The numeric fields of every EDGE line (tag dropped), one line per edge."""
    return "\n".join(line.split(None, 1)[1] for line in text.splitlines() if line.startswith("EDGE"))


def bench_g2o(path: Path, repeat: int) -> dict:
    """``read_g2o`` speed on one file beside ``numpy.loadtxt`` on its EDGE lines' numbers."""
    text = path.read_text(encoding="utf-8")
    size = len(text.encode("utf-8"))
    numeric = _edge_numeric_text(text)
    graph = read_g2o(path)
    read_s = best_time(lambda: read_g2o(path), repeat)
    baseline_s = best_time(lambda: np.loadtxt(io.StringIO(numeric), ndmin=2), repeat)
    return {
        "file": str(path),
        "poses": len(graph),
        "edges": len(graph.constraints),
        "mb": size / 1e6,
        "read_s": read_s,
        "read_mb_s": size / 1e6 / read_s,
        "baseline_input_mb": len(numeric) / 1e6,
        "baseline_loadtxt_s": baseline_s,
        "baseline_loadtxt_mb_s": len(numeric) / 1e6 / baseline_s,
    }


def gtsam_3d_graphs(folder: Path) -> list[Path]:
    """3D g2o files from the gtsam wheel: ``pose3example-grid`` as shipped, and ``sphere2500``
    (``EDGE3`` lines, no vertices) rewritten into ``folder`` as ``EDGE_SE3:QUAT`` with vertices
    chained from its consecutive edges. Empty when gtsam is not installed."""
    try:
        import gtsam
    except ImportError:
        return []
    grid = Path(gtsam.findExampleDataFile("pose3example-grid"))
    graph, _ = gtsam.readG2o(gtsam.findExampleDataFile("sphere2500.txt"), True)
    steps = {}
    for k in range(graph.size()):
        factor = graph.at(k)
        i, j = factor.keys()
        if j == i + 1:
            steps[i] = factor.measured()
    values, pose = gtsam.Values(), gtsam.Pose3()
    values.insert(0, pose)
    for i in range(len(steps)):
        pose = pose.compose(steps[i])
        values.insert(i + 1, pose)
    sphere = folder / "sphere2500.g2o"
    gtsam.writeG2o(graph, values, str(sphere))
    return [grid, sphere]


def bench_trajectory(path: Path, repeat: int, reader: Callable[[Path], object]) -> dict:
    """A trajectory reader's speed on one file beside ``numpy.loadtxt`` on the whole file."""
    size = path.stat().st_size
    poses = len(reader(path))
    read_s = best_time(lambda: reader(path), repeat)
    baseline_s = best_time(lambda: np.loadtxt(path, comments="#", ndmin=2), repeat)
    return {
        "file": str(path),
        "poses": poses,
        "mb": size / 1e6,
        "read_s": read_s,
        "read_mb_s": size / 1e6 / read_s,
        "baseline_loadtxt_s": baseline_s,
        "baseline_loadtxt_mb_s": size / 1e6 / baseline_s,
    }


def _rate_lines(entry: dict, reader: str) -> list[str]:
    name = f"{reader} {Path(entry['file']).name}"
    return [
        f"{name:<52} {entry['read_s'] * 1e3:>10.1f} "
        f"{entry['read_mb_s']:>11.1f} MB/s",
        f"{'  baseline np.loadtxt':<52} {entry['baseline_loadtxt_s'] * 1e3:>10.1f} "
        f"{entry['baseline_loadtxt_mb_s']:>11.1f} MB/s",
    ]


def _table(results: dict) -> str:
    carmen, images = results["carmen"], results["images"]
    lines = [
        f"{'what':<52} {'time [ms]':>10} {'rate':>16}",
        f"{'CARMEN parse_carmen_text (Intel, in memory)':<52} {carmen['parse_s'] * 1e3:>10.1f} "
        f"{carmen['parse_mb_s']:>11.1f} MB/s",
        f"{'CARMEN read_carmen (Intel .gz, gunzip incl.)':<52} {carmen['read_carmen_s'] * 1e3:>10.1f} "
        f"{carmen['read_carmen_mb_s']:>11.1f} MB/s",
        f"{'baseline np.loadtxt (FLASER numeric only)':<52} {carmen['baseline_loadtxt_s'] * 1e3:>10.1f} "
        f"{carmen['baseline_loadtxt_mb_s']:>11.1f} MB/s",
        f"{'Lip6 list_images':<52} {images['list_s'] * 1e3:>10.1f} {'':>16}",
        f"{'Lip6 decode all frames':<52} {images['decode_s'] * 1e3:>10.1f} "
        f"{images['decode_frames_s']:>8.0f} frames/s",
    ]
    for entry in results["mat"]:
        lines.append(f"{'read_loop_matrix ' + Path(entry['file']).name:<52} {entry['load_s'] * 1e3:>10.1f}")
    for entry in results.get("g2o", []):
        lines += _rate_lines(entry, "read_g2o")
    for key, reader in (("tum", "read_tum"), ("kitti", "read_kitti")):
        if key in results:
            lines += _rate_lines(results[key], reader)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks, write JSON to ``--out`` and print a table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None, help="data root (default $LOOPGRAPH_DATA)")
    parser.add_argument("--out", type=Path, default=Path("bench_parsers.json"))
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    root = data_root(args.data)
    if not root.is_dir():
        print(f"data root {root} not found (set LOOPGRAPH_DATA or pass --data)", file=sys.stderr)
        return 2
    logs = sorted((root / "carmen").glob("*.log.gz"), key=lambda p: len(gzip.decompress(p.read_bytes())))
    mats = sorted([*(root / "lip6_outdoor").glob("*.mat"), *(root / "loop_groundtruth").glob("*.mat")])
    graphs = sorted((root / "posegraphs").glob("*/*.g2o"), key=lambda p: p.stat().st_size)
    tum = max((root / "trajectories" / "tum").glob("*.txt"), key=lambda p: p.stat().st_size)
    kitti = max((root / "trajectories" / "kitti").glob("*.txt"), key=lambda p: p.stat().st_size)
    with tempfile.TemporaryDirectory() as tmp:
        results = {
            "repeat": args.repeat,
            "carmen": bench_carmen(logs[-1], args.repeat),
            "images": bench_images(root / "lip6_outdoor" / "images", args.repeat),
            "mat": bench_mat(mats, args.repeat),
            "g2o": [bench_g2o(p, args.repeat) for p in [graphs[-1], *gtsam_3d_graphs(Path(tmp))]],
            "tum": bench_trajectory(tum, args.repeat, lambda p: read_tum(p, duplicates="last")),
            "kitti": bench_trajectory(kitti, args.repeat, read_kitti),
        }
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(_table(results))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
