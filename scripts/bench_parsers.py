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

Usage: ``python scripts/bench_parsers.py [--data ROOT] [--out bench_parsers.json] [--repeat 3]``.
The data root defaults to ``$LOOPGRAPH_DATA``, else ``../shared/data`` beside the repository.
"""

from __future__ import annotations

import argparse
import gzip
import io
import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from frontend.datasets.carmen import parse_carmen_text, read_carmen  # noqa: E402
from frontend.datasets.images import list_images, read_image_folder  # noqa: E402
from frontend.datasets.loop_truth import read_loop_matrix  # noqa: E402

__all__ = ["bench_carmen", "bench_images", "bench_mat", "best_time", "data_root", "main"]


def data_root() -> Path:
    """``$LOOPGRAPH_DATA`` if set, else ``../shared/data`` beside the repository."""
    return Path(os.environ.get("LOOPGRAPH_DATA", REPO.parent / "shared" / "data"))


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
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks, write JSON to ``--out`` and print a table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=None, help="data root (default $LOOPGRAPH_DATA)")
    parser.add_argument("--out", type=Path, default=Path("bench_parsers.json"))
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    root = args.data or data_root()
    if not root.is_dir():
        print(f"data root {root} not found (set LOOPGRAPH_DATA or pass --data)", file=sys.stderr)
        return 2
    logs = sorted((root / "carmen").glob("*.log.gz"), key=lambda p: len(gzip.decompress(p.read_bytes())))
    mats = sorted([*(root / "lip6_outdoor").glob("*.mat"), *(root / "loop_groundtruth").glob("*.mat")])
    results = {
        "repeat": args.repeat,
        "carmen": bench_carmen(logs[-1], args.repeat),
        "images": bench_images(root / "lip6_outdoor" / "images", args.repeat),
        "mat": bench_mat(mats, args.repeat),
    }
    args.out.write_text(json.dumps(results, indent=2) + "\n")
    print(_table(results))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
