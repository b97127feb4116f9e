"""Convert your own run (an image folder plus TUM pose files) into a loopgraph dataset folder.

The images are taken in natural file order (``img2`` before ``img10``). Their time stamps come
from ``--stamps`` (lines ``timestamp filename``, as TUM RGB-D's ``rgb.txt``), else from the file
names when they are numbers (``1305031102.175304.png``), else frame ``i`` is stamped ``i`` s.
``--odometry`` and ``--ground-truth`` are TUM trajectory files (``timestamp tx ty tz qx qy qz
qw``); each image gets the pose nearest in time (within ``--max-diff`` seconds, else an error
naming the image), projected to SE(2) (x, y and the yaw). The result is what ``loopgraph
simulate`` writes: ``loopgraph info OUT`` checks it, ``loopgraph detect OUT`` and (with
odometry) ``loopgraph process OUT`` run on it. Usage::

    python scripts/images_to_dataset.py IMAGES --out OUT [--stamps rgb.txt] [--odometry odom.tum]
        [--ground-truth gt.tum] [--camera pinhole|equirectangular] [--loops pairs.csv]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from loopgraph.eval.trajectory_io import read_tum
from loopgraph.frontend.datasets.folder import write_dataset
from loopgraph.frontend.datasets.images import list_images, read_image_folder
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.geometry import se3_to_se2
from loopgraph.frontend.types import CAMERA_MODELS, Sequence


def image_stamps(files: list[Path], stamps_file: Path | None) -> np.ndarray:
    """Time stamp of each image [s], shape (N,): from ``stamps_file``, the names, or the order."""
    if stamps_file is not None:
        by_name: dict[str, float] = {}
        for number, line in enumerate(stamps_file.read_text(encoding="utf-8").splitlines(), start=1):
            fields = line.split()
            if not fields or fields[0].startswith("#"):
                continue
            try:
                by_name[Path(fields[1]).name] = float(fields[0])
            except (IndexError, ValueError):
                raise DataError(stamps_file, "expected 'timestamp filename'", number) from None
        missing = [f.name for f in files if f.name not in by_name]
        if missing:
            raise DataError(stamps_file, f"no time stamp for {len(missing)} image(s), first {missing[0]}")
        return np.array([by_name[f.name] for f in files])
    try:
        return np.array([float(f.stem) for f in files])
    except ValueError:
        return np.arange(len(files), dtype=np.float64)


def poses_at(path: Path, stamps: np.ndarray, files: list[Path], max_diff: float) -> np.ndarray:
    """SE(2) pose of each image from a TUM file (nearest stamp), shape (N, 3, 3)."""
    trajectory = read_tum(path)
    order = np.argsort(trajectory.stamps)
    times, poses = trajectory.stamps[order], trajectory.poses[order]
    right = np.clip(np.searchsorted(times, stamps), 1, len(times) - 1)
    nearest = np.where(np.abs(times[right - 1] - stamps) <= np.abs(times[right] - stamps), right - 1, right)
    gap = np.abs(times[nearest] - stamps)
    if np.any(gap > max_diff):
        k = int(np.argmax(gap > max_diff))
        raise DataError(path, f"no pose within {max_diff} s of image {files[k].name} (stamp {stamps[k]})")
    return se3_to_se2(poses[nearest])


def convert(args: argparse.Namespace) -> Path:
    """Read the inputs named by ``args`` and write the dataset folder; returns it."""
    files = list_images(args.images)
    if not files:
        raise DataError(args.images, "no image files")
    stamps = image_stamps(files, args.stamps)
    if np.any(np.diff(stamps) <= 0):
        raise DataError(args.stamps or args.images, "image time stamps are not strictly increasing")
    odometry = poses_at(args.odometry, stamps, files, args.max_diff) if args.odometry else None
    truth = poses_at(args.ground_truth, stamps, files, args.max_diff) if args.ground_truth else None
    if odometry is not None:  # the odometry frame starts at the first image
        odometry = np.linalg.inv(odometry[0]) @ odometry
    # The library's image-folder reader takes a CSV of stamps and poses and decodes lazily, so a
    # long run never sits in memory; the CSV is only a step towards the dataset folder.
    columns = ["filename", "timestamp"]
    table: list[np.ndarray] = [stamps]
    for prefix, poses in (("odom", odometry), ("gt", truth)):
        if poses is not None:
            columns += [f"{prefix}_x", f"{prefix}_y", f"{prefix}_theta"]
            table += [poses[:, 0, 2], poses[:, 1, 2], np.arctan2(poses[:, 1, 0], poses[:, 0, 0])]
    with tempfile.TemporaryDirectory() as scratch:
        csv_path = Path(scratch) / "frames.csv"
        rows = [",".join(columns)]
        rows += [",".join([f.name] + [repr(float(col[k])) for col in table]) for k, f in enumerate(files)]
        csv_path.write_text("\n".join(rows) + "\n", encoding="utf-8")
        lazy = read_image_folder(args.images, camera=args.camera, csv=csv_path, loop_truth=args.loops)
        sequence = Sequence(
            name=args.name or args.images.resolve().name,
            frames=lazy.frames,
            sensors=lazy.sensors,
            loop_truth=lazy.loop_truth,
            provenance={"generator": "scripts/images_to_dataset.py", "images": str(args.images.resolve())},
        )
        return write_dataset(sequence, args.out, overwrite=args.overwrite)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("images", type=Path, help="folder of images")
    parser.add_argument("--out", type=Path, required=True, help="dataset folder to write")
    parser.add_argument("--stamps", type=Path, default=None, help="'timestamp filename' lines (TUM rgb.txt)")
    parser.add_argument("--odometry", type=Path, default=None, help="TUM file of odometry poses")
    parser.add_argument("--ground-truth", type=Path, default=None, help="TUM file of reference poses")
    parser.add_argument("--loops", type=Path, default=None, help="query,match pairs of true loops")
    parser.add_argument("--camera", default="pinhole", choices=CAMERA_MODELS, help="camera model")
    parser.add_argument("--max-diff", type=float, default=0.05, help="largest image-pose time gap [s]")
    parser.add_argument("--name", default=None, help="dataset name (default: the image folder's)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing folder")
    args = parser.parse_args(argv)
    try:
        out = convert(args)
    except (DataError, ValueError) as error:
        print(f"images_to_dataset: error: {error}", file=sys.stderr)
        return 2
    print(f"wrote {out} ({len(list_images(args.images))} frames); check it with: loopgraph info {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
