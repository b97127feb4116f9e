"""What a dataset holds, without running anything on it: ``describe(path) -> dict``.

Covers the kinds the front end reads (the back end and evaluation formats, g2o graphs and
TUM / KITTI trajectories, are described by ``eval.dataset_info``, which calls this module for
everything else, so that ``frontend`` imports neither ``backend`` nor ``eval``):

===================  =====================================================================
kind                 detected by
===================  =====================================================================
``synthetic``        the word ``synthetic`` (the embedded world at its default config)
``dataset-folder``   a folder holding ``dataset.json`` (written by ``loopgraph simulate``)
``lip6-outdoor``     a folder holding ``images/`` and ``groundtruth_angeli2008.mat``
``image-folder``     a folder holding image files (``IMAGE_EXTENSIONS``)
``carmen``           a file named ``*.log`` or ``*.log.gz``
``loop-matrix``      a file named ``*.mat`` (one square loop ground-truth matrix)
===================  =====================================================================

Every description has ``kind``, ``path`` and ``frames``; the other keys appear where they apply:
``sensors`` (list of str), ``duration`` [s] (last stamp minus first; absent when the data has no
clock), ``path_length`` [m] (summed distance between consecutive reference positions),
``loop_pairs`` and ``loop_queries`` (positives and rows with a positive in the loop ground
truth), ``scans``, ``beams``, ``rear_scans``, ``odometry_records``, ``image_size`` ([W, H]
pixels), ``camera``, ``loop_truth`` (per ground-truth file: pairs and queries) and
``stamp_source``. Images are not decoded, except the first one for its size.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from loopgraph.frontend.errors import DataError

__all__ = ["FRONTEND_KINDS", "DatasetProblems", "describe", "detect_kind", "loop_counts", "path_length"]

FRONTEND_KINDS = ("synthetic", "dataset-folder", "lip6-outdoor", "image-folder", "carmen", "loop-matrix")
_LIP6_FILES = {"angeli": "groundtruth_angeli2008.mat", "tsintotas": "groundtruth_tsintotas.mat"}

log = logging.getLogger(__name__)


class DatasetProblems(DataError):
    """A dataset folder with one or more problems; ``problems`` lists each, one line apiece."""

    def __init__(self, folder: Path, problems: list[str]) -> None:
        super().__init__(folder, f"{len(problems)} problem(s): " + "; ".join(problems))
        self.problems = list(problems)


def path_length(positions: np.ndarray) -> float:
    """Length of the polyline through ``positions`` [m].

    Parameters
    ----------
    positions : ndarray, shape (N, 2) or (N, 3)
        Positions [m] in visiting order.

    Returns
    -------
    float
        Sum of the distances between consecutive positions; 0 for fewer than two.
    """
    p = np.asarray(positions, dtype=np.float64)
    if len(p) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def loop_counts(truth: np.ndarray) -> dict[str, int]:
    """``loop_pairs`` (True entries) and ``loop_queries`` (rows with one) of a loop matrix.

    Parameters
    ----------
    truth : ndarray, shape (N, N), bool
        Loop ground truth in the project's lower-triangular convention.
    """
    truth = np.asarray(truth, dtype=bool)
    return {"loop_pairs": int(truth.sum()), "loop_queries": int(truth.any(axis=1).sum())}


def detect_kind(path: str | Path) -> str | None:
    """The front-end kind of ``path`` (one of ``FRONTEND_KINDS``), or None when it is none of them.

    Raises
    ------
    DataError
        ``path`` does not exist (and is not the word ``synthetic``).
    """
    if str(path) == "synthetic":
        return "synthetic"
    path = Path(path)
    if not path.exists():
        raise DataError(path, "no such file or folder")
    if path.is_dir():
        if (path / "dataset.json").is_file():
            return "dataset-folder"
        if (path / "images").is_dir() and (path / _LIP6_FILES["angeli"]).is_file():
            return "lip6-outdoor"
        from loopgraph.frontend.datasets.images import IMAGE_EXTENSIONS

        if any(p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS for p in path.iterdir()):
            return "image-folder"
        return None
    if path.name.endswith((".log", ".log.gz")):
        return "carmen"
    if path.suffix.lower() == ".mat":
        return "loop-matrix"
    return None


def describe(path: str | Path) -> dict[str, Any]:
    """Describe the dataset at ``path`` (a front-end kind; see the module docstring).

    Parameters
    ----------
    path : str or path
        ``"synthetic"``, a folder or a file.

    Returns
    -------
    dict
        JSON-serialisable description: ``kind``, ``path``, ``frames`` and the keys that apply.

    Raises
    ------
    DataError
        Missing path, a path of no front-end kind, or any reader's error on the data.
    """
    kind = detect_kind(path)
    if kind is None:
        raise DataError(path, f"not a dataset of a known kind ({', '.join(FRONTEND_KINDS)})")
    return _DESCRIBERS[kind](path)


def _image_size(file: Path) -> list[int]:
    from loopgraph.frontend.datasets.images import decode_image

    image = decode_image(file)
    return [int(image.shape[1]), int(image.shape[0])]


def _synthetic(_spec: str | Path) -> dict[str, Any]:
    from loopgraph.frontend.datasets.synthetic import FRAME_PERIOD, SyntheticConfig, generate, route_poses

    config = SyntheticConfig()
    sequence = generate(config)
    n = len(sequence)
    return {
        "kind": "synthetic",
        "path": "synthetic",
        "frames": n,
        "sensors": list(sequence.sensors),
        "duration": float((n - 1) * FRAME_PERIOD),
        "path_length": path_length(route_poses(config)[:, :2]),
        **loop_counts(sequence.loop_truth),
        "scans": n,
        "beams": int(config.beams),
        "odometry_records": n,
        "image_size": [int(config.panorama_width), int(config.panorama_height)],
        "camera": "equirectangular",
        "seed": int(config.seed),
    }


def _csv_columns(path: Path, columns: tuple[int, ...]) -> np.ndarray:
    """Numeric ``columns`` of a CSV table already validated by its reader, shape (rows, len(columns))."""
    return np.loadtxt(path, delimiter=",", skiprows=1, usecols=columns, ndmin=2)


def _folder(path: str | Path) -> dict[str, Any]:
    from loopgraph.frontend.datasets.folder import dataset_problems, read_dataset

    folder = Path(path)
    problems = dataset_problems(folder)
    if problems:
        raise DatasetProblems(folder, problems)
    sequence = read_dataset(folder)
    meta = json.loads((folder / "dataset.json").read_text(encoding="utf-8"))
    n = len(sequence)
    stamps = _csv_columns(folder / "frames.csv", (1,))[:, 0]
    out: dict[str, Any] = {
        "kind": "dataset-folder",
        "path": str(folder),
        "name": sequence.name,
        "frames": n,
        "sensors": list(sequence.sensors),
        "duration": float(stamps[-1] - stamps[0]),
    }
    if "ground_truth" in sequence.sensors:
        out["path_length"] = path_length(_csv_columns(folder / "frames.csv", (5, 6)))
    if sequence.loop_truth is not None:
        out.update(loop_counts(sequence.loop_truth))
    if "scan" in sequence.sensors:
        out.update(scans=n, beams=len(meta["beam_angles"]))
    if "odometry" in sequence.sensors:
        out["odometry_records"] = n
    if "image" in sequence.sensors:
        out.update(image_size=[int(v) for v in meta["image_size"]], camera=meta["camera"])
    return out


def _lip6(path: str | Path) -> dict[str, Any]:
    from loopgraph.frontend.datasets.images import read_lip6_outdoor

    root = Path(path)
    sequence = read_lip6_outdoor(root, truth="angeli")
    truths = {"angeli": loop_counts(sequence.loop_truth)}
    if (root / _LIP6_FILES["tsintotas"]).is_file():
        truths["tsintotas"] = loop_counts(read_lip6_outdoor(root, truth="tsintotas").loop_truth)
    return {
        "kind": "lip6-outdoor",
        "path": str(root),
        "frames": len(sequence),
        "sensors": list(sequence.sensors),
        **truths["angeli"],
        "loop_truth": {
            name: {"file": _LIP6_FILES[name], "pairs": c["loop_pairs"], "queries": c["loop_queries"]}
            for name, c in truths.items()
        },
        "image_size": _image_size(sequence.frames.files[0]),
        "camera": "pinhole",
        "stamp_source": "index",
    }


def _image_folder(path: str | Path) -> dict[str, Any]:
    from loopgraph.frontend.datasets.images import read_image_folder

    sequence = read_image_folder(path)
    return {
        "kind": "image-folder",
        "path": str(path),
        "frames": len(sequence),
        "sensors": list(sequence.sensors),
        "image_size": _image_size(sequence.frames.files[0]),
        "stamp_source": "index",
    }


def _carmen(path: str | Path) -> dict[str, Any]:
    from loopgraph.frontend.datasets.carmen import read_carmen
    from loopgraph.frontend.datasets.carmen_sequence import carmen_sequence

    carmen = read_carmen(path)
    sequence = carmen_sequence(path, parsed=carmen)
    ranges = carmen.front.ranges
    beams = sorted({len(r) for r in ranges})
    out: dict[str, Any] = {
        "kind": "carmen",
        "path": str(path),
        "frames": len(sequence),
        "sensors": list(sequence.sensors),
        "path_length": path_length(np.asarray(carmen.front.poses)[:, :2]),
        "scans": len(carmen.front),
        "beams": beams[0] if len(beams) == 1 else beams,
        "odometry_records": int(len(carmen.odom)),
        "odometry_anchor_records": int(carmen.odom_anchor.sum()),
        "stamp_source": sequence.provenance["stamp_source"],
    }
    if out["stamp_source"] != "index":
        out["duration"] = float(sequence.frames[-1].stamp - sequence.frames[0].stamp)
    if carmen.rear is not None:
        out["rear_scans"] = len(carmen.rear)
    return out


def _loop_matrix(path: str | Path) -> dict[str, Any]:
    from loopgraph.frontend.datasets.loop_truth import read_loop_matrix

    truth = read_loop_matrix(path)
    return {"kind": "loop-matrix", "path": str(path), "frames": int(len(truth)), **loop_counts(truth)}


_DESCRIBERS = {
    "synthetic": _synthetic,
    "dataset-folder": _folder,
    "lip6-outdoor": _lip6,
    "image-folder": _image_folder,
    "carmen": _carmen,
    "loop-matrix": _loop_matrix,
}
