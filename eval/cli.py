"""The ``loopgraph`` command line: a thin shell over the library.

Parse, load config, call library functions, map known errors to one-line messages and exit
codes (2 for bad input or usage, 1 for anything unexpected). Logging is configured here only.
"""

from __future__ import annotations

import argparse
import logging
import shutil
import subprocess
import sys
from pathlib import Path

from frontend.errors import DataError

__all__ = ["main", "build_parser"]

log = logging.getLogger("loopgraph")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every sub-command."""
    parser = argparse.ArgumentParser(prog="loopgraph", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = parser.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("simulate", help="write the synthetic world as a dataset folder")
    sim.add_argument("--out", required=True, type=Path, help="output folder (must not exist or be empty)")
    sim.add_argument("--seed", type=int, default=None, help="world and noise seed (default 0)")
    sim.add_argument("--frames", type=int, default=None, help="number of frames")
    sim.add_argument("--overwrite", action="store_true", help="replace an existing non-empty folder")

    proc = sub.add_parser("process", help="detect loops, optimise, build the topological map")
    proc.add_argument("dataset", help="a dataset folder written by 'simulate', or the word 'synthetic'")
    proc.add_argument("--method", default=None, help="loop-closure method (default fs)")
    proc.add_argument("--robust", default=None, help="robust back-end option (default gnc)")
    proc.add_argument("--out", required=True, type=Path, help="output folder")
    proc.add_argument("--save", type=Path, default=None, help="also write a rerun recording (.rrd)")
    proc.add_argument(
        "--config", type=Path, default=None, help="TOML run config ([dataset] [method] [backend])"
    )
    proc.add_argument("--seed", type=int, default=None, help="synthetic world seed")
    proc.add_argument("--frames", type=int, default=None, help="synthetic world frames")
    proc.add_argument("--no-progress", action="store_true", help="no progress bar")

    view = sub.add_parser("view", help="open a run's rerun recording in the viewer")
    view.add_argument("path", type=Path, help="an output folder holding a .rrd, or the .rrd itself")
    return parser


def _cmd_simulate(args) -> int:
    from frontend.datasets.folder import write_dataset
    from frontend.datasets.synthetic import SyntheticConfig, generate

    options = {k: v for k, v in (("seed", args.seed), ("frames", args.frames)) if v is not None}
    sequence = generate(SyntheticConfig(**options))
    path = write_dataset(sequence, args.out, overwrite=args.overwrite)
    print(f"wrote {len(sequence)} frames to {path}")
    return 0


def _cmd_process(args) -> int:
    from backend.pipeline import BackendConfig, run_pipeline
    from eval.config_io import as_plain, load_config
    from eval.outputs import write_outputs
    from eval.progress import ProgressBar
    from frontend.datasets import load_sequence
    from frontend.methods import config_from_mapping, make_method

    config = load_config(args.config) if args.config else {"dataset": {}, "method": {}, "backend": {}}
    dataset_options = dict(config["dataset"])
    for key in ("seed", "frames"):
        if getattr(args, key) is not None:
            dataset_options[key] = getattr(args, key)
    method_options = dict(config["method"])
    method_name = args.method or method_options.pop("name", "fs")
    method_options.pop("name", None)
    backend_options = dict(config["backend"])
    if args.robust:
        backend_options["robust"] = args.robust

    sequence, dataset_config = load_sequence(args.dataset, dataset_options)
    method = make_method(method_name, method_options)
    backend = config_from_mapping(BackendConfig, backend_options)
    observers: list = []
    if not args.no_progress:
        observers.append(ProgressBar(len(sequence)))
    recorder = None
    if args.save is not None:
        from eval.recording import RerunRecorder

        args.save.parent.mkdir(parents=True, exist_ok=True)
        recorder = RerunRecorder(args.save)
        observers.append(recorder)

    try:
        run = run_pipeline(sequence, method, backend, observers)
    except BaseException:
        if recorder is not None:
            recorder.abort()
        raise
    effective = {
        "seed": dataset_config.get("seed", 0),
        "dataset": dataset_config,
        "method": {"name": method.name, **as_plain(method.config)},
        "backend": as_plain(backend),
    }
    metrics = write_outputs(args.out, sequence, run, effective)
    if recorder is not None:
        recorder.on_finished({"metrics": metrics, "out": str(args.out)})
    _print_summary(args.out, metrics, args.save)
    return 0


def _print_summary(out: Path, metrics: dict, recording: Path | None) -> None:
    print(f"outputs: {out.resolve()}")
    for key in ("frames", "loops_proposed", "loops_accepted", "places", "seconds"):
        print(f"  {key:22s} {metrics[key]}")
    for key in ("ate_rmse_odometry", "ate_rmse_optimized", "ate_ratio", "loop_precision", "loop_recall"):
        if key in metrics:
            print(f"  {key:22s} {metrics[key]:.4f}")
    if recording is not None:
        print(f"recording: {recording.resolve()}  (open with: loopgraph view {recording})")


def _find_recording(path: Path) -> Path:
    if path.is_file():
        return path
    if not path.is_dir():
        raise DataError(path, "no such file or folder")
    recordings = sorted(path.glob("*.rrd"))
    if not recordings:
        raise DataError(path, "holds no .rrd recording (run 'loopgraph process ... --save FILE.rrd')")
    return recordings[0]


def _cmd_view(args) -> int:
    recording = _find_recording(args.path)
    viewer = shutil.which("rerun")
    if viewer is None:
        raise DataError(None, "the rerun viewer is not on PATH (it comes with rerun-sdk)")
    print(f"opening {recording}")
    return subprocess.call([viewer, str(recording)])


COMMANDS = {"simulate": _cmd_simulate, "process": _cmd_process, "view": _cmd_view}


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return COMMANDS[args.command](args)
    except DataError as exc:
        print(f"loopgraph: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, FileExistsError) as exc:
        if args.verbose:
            raise
        print(f"loopgraph: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("loopgraph: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
