"""Image-sequence readers: a plain folder of images (optional CSV, optional loop truth) and Lip6 Outdoor.

Frames decode lazily: the ``Sequence`` holds file paths, and ``cv2.imread`` runs when a frame is
accessed (grey images stay ``(H, W)``, colour images become RGB ``(H, W, 3)``, an alpha channel
is dropped, 16-bit images are scaled to 8 bits). Files sort in natural order (``img2`` before
``img10``, ``000010`` after ``000009``).

The optional CSV has a header naming its columns among ``index`` or ``filename``, ``timestamp``,
``odom_x, odom_y, odom_theta`` and ``gt_x, gt_y, gt_theta`` (pose triples complete or absent);
one row per image, numeric and finite, timestamps strictly increasing. Without a CSV (or without
a ``timestamp`` column) frame ``i`` is stamped ``i`` seconds: there is no clock, only an order.
"""

from __future__ import annotations

import csv as csv_module
import math
import re
from collections.abc import Sequence as SequenceABC
from pathlib import Path

import cv2
import numpy as np

from loopgraph.frontend.datasets.lazy import LazyFrames
from loopgraph.frontend.datasets.loop_truth import read_loop_matrix, read_loop_pairs
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.geometry import se2
from loopgraph.frontend.types import CAMERA_MODELS, Frame, Sequence

__all__ = [
    "IMAGE_EXTENSIONS",
    "LazyImageFrames",
    "decode_image",
    "list_images",
    "natural_key",
    "read_image_csv",
    "read_image_folder",
    "read_lip6_outdoor",
]

IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".ppm", ".pgm", ".bmp")
_CSV_COLUMNS = (
    "index",
    "filename",
    "timestamp",
    "odom_x",
    "odom_y",
    "odom_theta",
    "gt_x",
    "gt_y",
    "gt_theta",
)
_LIP6_TRUTH = {
    "angeli": ("groundtruth_angeli2008.mat", "truth"),
    "tsintotas": ("groundtruth_tsintotas.mat", "groundTruthMatrixLip6O"),
}


def natural_key(name: str) -> tuple:
    """Sort key comparing digit runs as numbers, the rest case-insensitively."""
    return tuple(
        (0, int(part), part) if part.isdigit() else (1, part.lower(), part)
        for part in re.split(r"(\d+)", name)
    )


def list_images(folder: str | Path) -> list[Path]:
    """Image files of ``folder`` (extensions in ``IMAGE_EXTENSIONS``, any case), natural order."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(folder, "no such image folder")
    files = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS]
    return sorted(files, key=lambda p: natural_key(p.name))


def decode_image(path: Path) -> np.ndarray:
    """Decode one image file to uint8 RGB ``(H, W, 3)`` or grey ``(H, W)``.

    Raises
    ------
    DataError
        The file does not decode as an image.
    """
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.size == 0:
        raise DataError(path, "image file does not decode")
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)  # keep the 8 most significant bits
    elif image.dtype != np.uint8:
        raise DataError(path, f"unsupported image sample type {image.dtype}")
    if image.ndim == 3 and image.shape[2] == 1:
        return image[:, :, 0]
    if image.ndim == 3 and image.shape[2] == 4:
        return cv2.cvtColor(image, cv2.COLOR_BGRA2RGB)
    if image.ndim == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
    return image


class LazyImageFrames(LazyFrames):
    """Read-only sequence of ``Frame`` objects whose images decode on access.

    Parameters
    ----------
    files : sequence of Path
        One image file per frame, in frame order.
    camera : str
        Camera model of every image (one of ``CAMERA_MODELS``).
    stamps : ndarray, shape (N,)
        Frame times [s].
    odometry, ground_truth : ndarray, shape (N, 3, 3), optional
        Per-frame SE(2) poses.
    """

    def __init__(
        self,
        files: SequenceABC[Path],
        camera: str,
        stamps: np.ndarray,
        odometry: np.ndarray | None = None,
        ground_truth: np.ndarray | None = None,
    ) -> None:
        self._files = tuple(files)
        self._camera = camera
        self._stamps = np.asarray(stamps, dtype=np.float64)
        self._odometry = odometry
        self._ground_truth = ground_truth

    @property
    def files(self) -> tuple[Path, ...]:
        """The image file of each frame."""
        return self._files

    def __len__(self) -> int:
        return len(self._files)

    def _frame(self, i: int) -> Frame:
        return Frame(
            index=i,
            stamp=float(self._stamps[i]),
            image=decode_image(self._files[i]),
            camera=self._camera,
            odometry=None if self._odometry is None else self._odometry[i],
            ground_truth=None if self._ground_truth is None else self._ground_truth[i],
        )


def _csv_float(path: Path, line: int, column: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise DataError(path, f"column {column}: {text!r} is not a number", line) from None
    if not math.isfinite(value):
        raise DataError(path, f"column {column}: value {text!r} is not finite", line)
    return value


def _read_csv_rows(path: Path) -> tuple[list[str], list[tuple[int, list[str]]]]:
    """Header and (line number, fields) rows of the CSV; blank lines skipped."""
    if not path.is_file():
        raise DataError(path, "no such CSV file")
    with path.open(newline="", encoding="utf-8-sig", errors="replace") as handle:
        reader = csv_module.reader(handle)
        rows = [(reader.line_num, [f.strip() for f in row]) for row in reader if any(f.strip() for f in row)]
    if not rows:
        raise DataError(path, "empty CSV file")
    header = [name.lower() for name in rows[0][1]]
    unknown = sorted(set(header) - set(_CSV_COLUMNS))
    if unknown:
        raise DataError(path, f"unknown column(s) {unknown}; allowed: {list(_CSV_COLUMNS)}", rows[0][0])
    if len(set(header)) != len(header):
        raise DataError(path, "repeated column name", rows[0][0])
    if "index" in header and "filename" in header:
        raise DataError(path, "give either an index or a filename column, not both", rows[0][0])
    return header, rows[1:]


def _row_order(
    path: Path, header: list[str], rows: list[tuple[int, list[str]]], files: list[Path]
) -> list[int]:
    """For each image (in natural order) the position of its CSV row."""
    if "filename" in header:
        col = header.index("filename")
        position = {f.name: k for k, f in enumerate(files)}
        order = [-1] * len(files)
        for r, (line, fields) in enumerate(rows):
            name = Path(fields[col]).name
            if name not in position:
                raise DataError(path, f"filename {fields[col]!r} is not an image of the folder", line)
            if order[position[name]] >= 0:
                raise DataError(path, f"filename {name!r} listed twice", line)
            order[position[name]] = r
        return order
    if "index" in header:
        col = header.index("index")
        order = [-1] * len(files)
        for r, (line, fields) in enumerate(rows):
            text = fields[col]
            if not text.isdigit() or int(text) >= len(files):
                raise DataError(path, f"index {text!r} is not a frame index 0..{len(files) - 1}", line)
            if order[int(text)] >= 0:
                raise DataError(path, f"index {text} listed twice", line)
            order[int(text)] = r
        return order
    return list(range(len(rows)))


def _pose_columns(path: Path, header: list[str], table: np.ndarray, prefix: str) -> np.ndarray | None:
    names = [f"{prefix}_x", f"{prefix}_y", f"{prefix}_theta"]
    present = [n in header for n in names]
    if not any(present):
        return None
    if not all(present):
        missing = [n for n, p in zip(names, present, strict=True) if not p]
        raise DataError(path, f"pose columns incomplete: missing {missing}")
    return se2(*(table[:, header.index(n)] for n in names))


def read_image_csv(path: str | Path, files: list[Path]) -> tuple[np.ndarray | None, dict[str, np.ndarray]]:
    """Per-image timestamps and poses from the CSV described in the module docstring.

    Parameters
    ----------
    path : path
        The CSV file.
    files : list of Path
        The images, in frame order.

    Returns
    -------
    stamps : ndarray, shape (N,), or None
        Frame times [s], when the CSV has a ``timestamp`` column.
    poses : dict
        ``"odometry"`` and / or ``"ground_truth"``: SE(2) stacks, shape (N, 3, 3).
    """
    path = Path(path)
    header, rows = _read_csv_rows(path)
    if len(rows) != len(files):
        raise DataError(path, f"{len(rows)} data rows for {len(files)} images")
    for line, fields in rows:
        if len(fields) != len(header):
            raise DataError(path, f"{len(fields)} fields, header has {len(header)}", line)
    order = _row_order(path, header, rows, files)
    numeric = [c for c in header if c not in ("index", "filename")]
    table = np.zeros((len(files), len(header)))
    for frame, r in enumerate(order):
        line, fields = rows[r]
        for column in numeric:
            table[frame, header.index(column)] = _csv_float(path, line, column, fields[header.index(column)])
    stamps = None
    if "timestamp" in header:
        stamps = table[:, header.index("timestamp")]
        back = np.nonzero(np.diff(stamps) <= 0)[0]
        if len(back):
            line = rows[order[back[0] + 1]][0]
            raise DataError(path, "timestamps must be strictly increasing in frame order", line)
    poses = {}
    for key, prefix in (("odometry", "odom"), ("ground_truth", "gt")):
        stack = _pose_columns(path, header, table, prefix)
        if stack is not None:
            poses[key] = stack
    return stamps, poses


def _loop_truth(path: Path, n: int, variable: str | None = None) -> np.ndarray:
    if path.suffix.lower() == ".mat":
        truth = read_loop_matrix(path, variable)
    else:
        truth = read_loop_pairs(path, n)
    if truth.shape != (n, n):
        raise DataError(path, f"loop matrix is {truth.shape[0]}x{truth.shape[1]} but there are {n} images")
    return truth


def read_image_folder(
    path: str | Path,
    *,
    camera: str = "pinhole",
    csv: Path | None = None,
    loop_truth: Path | None = None,
) -> Sequence:
    """A lazily decoded image ``Sequence`` from a folder.

    Parameters
    ----------
    path : path
        Folder holding the images (not searched recursively).
    camera : str
        Camera model: ``"pinhole"``, ``"equirectangular"`` or ``"catadioptric"``.
    csv : path, optional
        Per-image timestamps and poses (see the module docstring).
    loop_truth : path, optional
        ``.mat`` loop matrix or ``query,match`` CSV pair list; its size must match the images.

    Returns
    -------
    Sequence
        ``sensors`` lists ``"image"`` plus ``"odometry"`` / ``"ground_truth"`` when the CSV has
        them; frames decode on access.
    """
    if camera not in CAMERA_MODELS:
        raise ValueError(f"camera must be one of {CAMERA_MODELS}, got {camera!r}")
    folder = Path(path)
    files = list_images(folder)
    if not files:
        raise DataError(folder, f"no image files ({', '.join(IMAGE_EXTENSIONS)})")
    stamps, poses = (None, {}) if csv is None else read_image_csv(csv, files)
    stamps = np.arange(len(files), dtype=np.float64) if stamps is None else stamps
    truth = None if loop_truth is None else _loop_truth(Path(loop_truth), len(files))
    provenance = {"path": str(folder.resolve()), "kind": "image-folder", "camera": camera}
    if csv is not None:
        provenance["csv"] = str(Path(csv).resolve())
    if loop_truth is not None:
        provenance["loop_truth"] = str(Path(loop_truth).resolve())
    frames = LazyImageFrames(files, camera, stamps, poses.get("odometry"), poses.get("ground_truth"))
    return Sequence(
        name=folder.name,
        frames=frames,
        sensors=("image", *(key for key in ("odometry", "ground_truth") if key in poses)),
        loop_truth=truth,
        provenance=provenance,
    )


def read_lip6_outdoor(root: str | Path, *, truth: str | None = "angeli") -> Sequence:
    """Lip6 Outdoor (Angeli et al. 2008): 1063 pinhole frames, no odometry or poses.

    Parameters
    ----------
    root : path
        The ``lip6_outdoor`` folder (holding ``images/`` and the ground-truth ``.mat`` files).
    truth : {"angeli", "tsintotas", None}
        Which loop ground truth to attach: the authors' original (3704 positives) or Tsintotas'
        looser superset (19571 positives).

    Returns
    -------
    Sequence
        Frames stamped by index [s] (the dataset has no clock).
    """
    if truth is not None and truth not in _LIP6_TRUTH:
        raise ValueError(f"truth must be one of {sorted(_LIP6_TRUTH)} or None, got {truth!r}")
    root = Path(root)
    sequence = read_image_folder(root / "images", camera="pinhole")
    provenance = dict(
        sequence.provenance, path=str(root.resolve()), kind="lip6_outdoor", truth=truth or "none"
    )
    matrix = None
    if truth is not None:
        name, variable = _LIP6_TRUTH[truth]
        matrix = _loop_truth(root / name, len(sequence), variable)
        provenance["loop_truth"] = str((root / name).resolve())
    return Sequence(
        name="lip6_outdoor",
        frames=sequence.frames,
        sensors=sequence.sensors,
        loop_truth=matrix,
        provenance=provenance,
    )
