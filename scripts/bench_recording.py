"""What a rerun recording costs a run: run time with and without ``--save``, and bytes per frame.

Runs ``loopgraph.process("synthetic", ...)`` in this process, method ``fs`` and the default
back end, on the demo (``SyntheticConfig()``, 692 frames) and on a long run (``--frames``, default
5000: the route repeats in laps), each once without a recording and once with one
(``recording=DIR/<case>.rrd``), every run in a fresh Python process (no cache carries over),
alternating so that load on the machine hits both alike;
``--repeats`` pairs per case. Figures per case: the wall and CPU seconds of each variant (CPU
includes rerun's encoder and writer threads), their ratio (with / without; the target is
<= 1.20), the recording's size and its bytes per frame.

Writes ``DIR/bench_recording.json`` and ``DIR/bench_recording.md``; the recordings are deleted
unless ``--keep``.

Usage::

    python scripts/bench_recording.py --out results/bench_recording [--frames 5000] [--repeats 1]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from loopgraph.eval.api import process

__all__ = ["time_run", "time_run_fresh", "bench_case", "main"]

TARGET_RATIO = 1.20


def time_run(frames: int | None, recording: Path | None) -> dict[str, float]:
    """Wall and CPU seconds of one ``process`` run (no output folder), with or without a recording."""
    options = {} if frames is None else {"frames": frames}
    wall, cpu = time.perf_counter(), time.process_time()
    result = process("synthetic", method="fs", dataset_options=options, recording=recording or False)
    figures = {"wall": time.perf_counter() - wall, "cpu": time.process_time() - cpu}
    figures["frames"] = len(result.run.stamps)
    return figures


def time_run_fresh(frames: int | None, recording: Path | None) -> dict[str, float]:
    """``time_run`` in a new Python process: no cache or warm-up from the previous run helps it."""
    code = (
        "import json, sys\n"
        "from pathlib import Path\n"
        "sys.path.insert(0, sys.argv[1])\n"
        "from bench_recording import time_run\n"
        "frames = None if sys.argv[2] == '-' else int(sys.argv[2])\n"
        "recording = None if sys.argv[3] == '-' else Path(sys.argv[3])\n"
        "print(json.dumps(time_run(frames, recording)))\n"
    )
    here = str(Path(__file__).resolve().parent)
    args = [here, "-" if frames is None else str(frames), str(recording or "-")]
    out = subprocess.run([sys.executable, "-c", code, *args], check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def bench_case(name: str, frames: int | None, out: Path, repeats: int, keep: bool) -> dict[str, Any]:
    """Alternate runs without and with a recording; the medians, their ratios and the file size."""
    plain, saved, size = [], [], 0
    for k in range(repeats):
        plain.append(time_run_fresh(frames, None))
        path = out / f"{name}-{k}.rrd"
        saved.append(time_run_fresh(frames, path))
        size = path.stat().st_size
        if not keep:
            path.unlink()
        print(f"{name} #{k}: without {plain[-1]['wall']:.1f} s, with {saved[-1]['wall']:.1f} s", flush=True)
    n = int(plain[0]["frames"])
    med = {
        variant: {key: statistics.median(r[key] for r in runs) for key in ("wall", "cpu")}
        for variant, runs in (("without", plain), ("with", saved))
    }
    return {
        "case": name,
        "frames": n,
        "repeats": repeats,
        "seconds": med,
        "wall_ratio": med["with"]["wall"] / med["without"]["wall"],
        "cpu_ratio": med["with"]["cpu"] / med["without"]["cpu"],
        "recording_bytes": size,
        "bytes_per_frame": size / n,
    }


def _markdown(rows: list[dict[str, Any]]) -> str:
    lines = [
        "# Recording overhead (`scripts/bench_recording.py`)",
        "",
        f"Python {platform.python_version()}, {platform.machine()}; target: with / without"
        f" <= {TARGET_RATIO}.",
        "",
        "| case | frames | wall without [s] | wall with [s] | wall ratio | CPU ratio | recording [MB] "
        "| bytes / frame |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for r in rows:
        s = r["seconds"]
        lines.append(
            f"| {r['case']} | {r['frames']} | {s['without']['wall']:.1f} | {s['with']['wall']:.1f} "
            f"| {r['wall_ratio']:.3f} | {r['cpu_ratio']:.3f} | {r['recording_bytes'] / 1e6:.1f} "
            f"| {r['bytes_per_frame']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, type=Path, help="folder for the figures")
    parser.add_argument("--frames", type=int, default=5000, help="frames of the long synthetic run")
    parser.add_argument("--repeats", type=int, default=1, help="runs per variant and case")
    parser.add_argument("--only", choices=("demo", "long"), help="run one case only")
    parser.add_argument("--keep", action="store_true", help="keep the recordings")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    cases = [("demo", None), (f"synthetic-{args.frames}", args.frames)]
    if args.only:
        cases = cases[:1] if args.only == "demo" else cases[1:]
    rows = [bench_case(name, frames, args.out, args.repeats, args.keep) for name, frames in cases]
    (args.out / "bench_recording.json").write_text(json.dumps(rows, indent=2) + "\n")
    text = _markdown(rows)
    (args.out / "bench_recording.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
