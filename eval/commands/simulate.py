"""``loopgraph simulate``: write the synthetic world as a dataset folder."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add this command's parser."""
    sim = subparsers.add_parser("simulate", help="write the synthetic world as a dataset folder")
    sim.add_argument("--out", required=True, type=Path, help="output folder (must not exist or be empty)")
    sim.add_argument("--seed", type=int, default=None, help="world and noise seed (default 0)")
    sim.add_argument("--frames", type=int, default=None, help="number of frames")
    sim.add_argument("--overwrite", action="store_true", help="replace an existing non-empty folder")
    sim.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Render the world and write it."""
    from loopgraph.frontend.datasets.folder import write_dataset
    from loopgraph.frontend.datasets.synthetic import SyntheticConfig, generate

    options = {k: v for k, v in (("seed", args.seed), ("frames", args.frames)) if v is not None}
    sequence = generate(SyntheticConfig(**options))
    path = write_dataset(sequence, args.out, overwrite=args.overwrite)
    print(f"wrote {len(sequence)} frames to {path}")
    return 0
