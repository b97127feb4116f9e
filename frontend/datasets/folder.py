"""A dataset on disk: a folder of PNG images and CSV tables described by ``dataset.json``.

Layout (every table has a header row; floats are written with ``repr``, which reads back
to exactly the same value)::

    dataset.json   name, format version, frame count, sensors, camera model, image size and
                   channels, laser beam angles and max range, whether loops.csv exists, provenance
    frames.csv     index,stamp,odom_x,odom_y,odom_theta,gt_x,gt_y,gt_theta (poses as SE(2)
                   x [m], y [m], theta [rad]; the fields of a sensor the dataset lacks are empty)
    scans.csv      index,r0,...,r{B-1}: one row of ranges [m] per frame (sensor "scan")
    loops.csv      query,match: the ground-truth loop pairs (when the sequence has loop truth)
    images/        000000.png, 000001.png, ...: lossless RGB (or grey) images (sensor "image")

``write_dataset`` builds the folder beside its target and renames it into place, so a reader
never sees a half-written dataset. ``read_dataset`` checks everything and raises ``DataError``
(one line naming the file, and the line for CSV problems); images are decoded on access.
"""

from __future__ import annotations

import contextlib
import csv
import json
import math
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from loopgraph.frontend.atomic import staged_folder
from loopgraph.frontend.datasets.lazy import LazyFrames
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.geometry import se2, se2_params
from loopgraph.frontend.types import Frame, LaserScan, Sequence

__all__ = ["FORMAT", "FRAMES_HEADER", "write_dataset", "read_dataset", "dataset_problems", "FolderFrames"]

FORMAT = "loopgraph-dataset"
_VERSION = 1
FRAMES_HEADER = ("index", "stamp", "odom_x", "odom_y", "odom_theta", "gt_x", "gt_y", "gt_theta")
_SENSORS = ("image", "scan", "odometry", "ground_truth")


def _image_name(index: int) -> str:
    return f"{index:06d}.png"


def _json_default(value: Any) -> Any:
    """Make numpy values, paths and tuples in provenance JSON-serialisable."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def _pose_fields(pose: np.ndarray | None, what: str, index: int) -> list[str]:
    if pose is None:
        return ["", "", ""]
    if pose.shape != (3, 3):
        raise DataError(None, f"frame {index}: {what} is {pose.shape}; the format holds SE(2) poses only")
    return [repr(float(v)) for v in se2_params(pose)]


def _sensors_of(frame: Frame) -> tuple[str, ...]:
    present = {"image": frame.image, "scan": frame.scan, "odometry": frame.odometry,
               "ground_truth": frame.ground_truth}
    return tuple(name for name in _SENSORS if present[name] is not None)


def _encode_png(image: np.ndarray, index: int) -> bytes:
    bgr = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2BGR)  # OpenCV writes BGR
    ok, data = cv2.imencode(".png", bgr)
    if not ok:
        raise DataError(None, f"frame {index}: PNG encoding failed")
    return data.tobytes()


def _open_out(path: Path):
    return open(path, "w", newline="", encoding="utf-8")


def _write_contents(sequence: Sequence, folder: Path) -> None:
    """Write every file of the dataset into ``folder`` (which exists and is empty)."""
    n = len(sequence)
    if n == 0:
        raise DataError(None, f"sequence {sequence.name!r} has no frames; nothing to write")
    first = sequence.frames[0]
    sensors = _sensors_of(first)
    meta: dict[str, Any] = {"format": FORMAT, "version": _VERSION, "name": sequence.name, "frames": n,
                            "sensors": list(sensors), "camera": None, "image_size": None,
                            "image_channels": None, "beam_angles": None, "max_range": None}
    if first.image is not None:
        meta.update(camera=first.camera, image_size=[first.image.shape[1], first.image.shape[0]],
                    image_channels=1 if first.image.ndim == 2 else 3)
        (folder / "images").mkdir()
    if first.scan is not None:
        meta.update(beam_angles=[float(a) for a in first.scan.angles], max_range=first.scan.max_range)
    with contextlib.ExitStack() as files:
        frames_out = csv.writer(files.enter_context(_open_out(folder / "frames.csv")), lineterminator="\n")
        frames_out.writerow(FRAMES_HEADER)
        if first.scan is not None:
            scans_out = csv.writer(files.enter_context(_open_out(folder / "scans.csv")), lineterminator="\n")
            scans_out.writerow(["index", *(f"r{k}" for k in range(len(first.scan.ranges)))])
        previous = -math.inf
        for k in range(n):
            frame = first if k == 0 else sequence.frames[k]
            if frame.index != k or not frame.stamp > previous:
                raise DataError(None, f"frame {k}: index {frame.index} and stamp {frame.stamp} must be {k} "
                                      f"and after the previous stamp {previous}")
            previous = frame.stamp
            if _sensors_of(frame) != sensors:
                raise DataError(None, f"frame {k} has sensors {_sensors_of(frame)}, frame 0 has {sensors}")
            if frame.image is not None:
                shape = first.image.shape
                if frame.image.shape != shape or frame.camera != first.camera:
                    raise DataError(None, f"frame {k}: image {frame.image.shape} {frame.camera} differs "
                                          f"from frame 0's {shape} {first.camera}")
                (folder / "images" / _image_name(k)).write_bytes(_encode_png(frame.image, k))
            if frame.scan is not None:
                if frame.scan.max_range != first.scan.max_range or not np.array_equal(
                        frame.scan.angles, first.scan.angles):
                    raise DataError(None, f"frame {k}: scan beams differ from frame 0's")
                scans_out.writerow([k, *(repr(float(r)) for r in frame.scan.ranges)])
            frames_out.writerow([k, repr(float(frame.stamp)), *_pose_fields(frame.odometry, "odometry", k),
                                 *_pose_fields(frame.ground_truth, "ground truth", k)])
    meta["loop_truth"] = sequence.loop_truth is not None
    if sequence.loop_truth is not None:
        if np.triu(sequence.loop_truth).any():
            raise DataError(None, "loop_truth marks a pair with match >= query; only j < i may be True")
        with _open_out(folder / "loops.csv") as loops_csv:
            out = csv.writer(loops_csv, lineterminator="\n")
            out.writerow(["query", "match"])
            out.writerows(np.argwhere(sequence.loop_truth).tolist())
    meta["provenance"] = dict(sequence.provenance)
    text = json.dumps(meta, indent=2, default=_json_default)
    (folder / "dataset.json").write_text(text + "\n", encoding="utf-8")


def write_dataset(sequence: Sequence, out_dir: str | Path, overwrite: bool = False) -> Path:
    """Write ``sequence`` as a dataset folder (see the module doc for the layout).

    Every frame is accessed once (synthetic frames are rendered then). The folder is built as a
    hidden temporary folder beside ``out_dir`` and renamed into place at the end; on any error
    the temporary folder is removed and ``out_dir`` is left as it was.

    Parameters
    ----------
    sequence : Sequence
        Any sequence; only the sensors frame 0 has are written, and every frame must have the
        same ones. Poses must be SE(2).
    out_dir : path-like
        The dataset folder: must not exist or be empty, unless ``overwrite``.
    overwrite : bool
        Replace an existing non-empty folder.

    Returns
    -------
    Path
        ``out_dir``.

    Raises
    ------
    DataError
        ``out_dir`` is a file, a non-empty folder while ``overwrite`` is False, or cannot be
        created; or the sequence is empty or inconsistent (names the frame).
    """
    out = Path(out_dir)
    with staged_folder(out, overwrite) as stage:
        try:
            _write_contents(sequence, stage)
        except DataError as error:
            raise DataError(out, error.problem) from None
    return out


def _read_table(path: Path, header: tuple[str, ...] | None = None) -> list[tuple[int, list[str]]]:
    """Rows of a CSV file as ``(line number, fields)`` after checking its header and field counts."""
    if not path.is_file():
        raise DataError(path, "missing")
    try:
        with open(path, newline="", encoding="utf-8") as handle:
            lines = list(csv.reader(handle))
    except (OSError, UnicodeDecodeError, csv.Error) as error:
        raise DataError(path, f"unreadable: {error}") from None
    if not lines:
        raise DataError(path, "empty file: no header row", line=1)
    if header is not None and tuple(lines[0]) != header:
        raise DataError(path, f"header must be {','.join(header)}, got {','.join(lines[0])}", line=1)
    width = len(lines[0])
    rows = []
    for number, fields in enumerate(lines[1:], start=2):
        if not fields:
            continue  # a blank line, e.g. at the end
        if len(fields) != width:
            problem = f"expected {width} fields, got {len(fields)} (truncated line?)"
            raise DataError(path, problem, line=number)
        rows.append((number, fields))
    return rows


def _number(path: Path, line: int, column: str, text: str, integer: bool = False) -> float:
    try:
        value = int(text) if integer else float(text)
    except ValueError:
        raise DataError(path, f"column {column}: {text!r} is not {'an integer' if integer else 'a number'}",
                        line=line) from None
    if not math.isfinite(value):
        raise DataError(path, f"column {column}: {text} (NaN or inf)", line=line)
    return value


def _check_index(path: Path, line: int, text: str, expected: int) -> None:
    if _number(path, line, "index", text, integer=True) != expected:
        raise DataError(path, f"index {text} where {expected} was expected (rows in order)", line=line)


def _read_meta(folder: Path) -> dict:
    path = folder / "dataset.json"
    if not path.is_file():
        raise DataError(path, "missing")
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as error:
        raise DataError(path, f"invalid JSON: {error.msg}", line=error.lineno) from None
    except (OSError, UnicodeDecodeError) as error:
        raise DataError(path, f"unreadable: {error}") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise DataError(path, f"not a {FORMAT} description")
    for key in ("name", "frames", "sensors", "camera", "image_size", "beam_angles", "max_range",
                "loop_truth", "provenance"):
        if key not in meta:
            raise DataError(path, f"missing key {key!r}")
    unknown = set(meta["sensors"]) - set(_SENSORS)
    if unknown:
        raise DataError(path, f"unknown sensors {sorted(unknown)}")
    if "image" in meta["sensors"] and (meta["camera"] is None or meta["image_size"] is None):
        raise DataError(path, "sensor image needs camera and image_size")
    if "scan" in meta["sensors"] and (not meta["beam_angles"] or not meta["max_range"]):
        raise DataError(path, "sensor scan needs beam_angles and max_range")
    return meta


def _read_frames(folder: Path, sensors: list[str]) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    path = folder / "frames.csv"
    rows = _read_table(path, FRAMES_HEADER)
    if not rows:
        raise DataError(path, "no frames: the table has a header only")
    values = np.zeros((len(rows), 7))
    columns = FRAMES_HEADER[1:]
    wanted = [True] + [("odometry" in sensors)] * 3 + [("ground_truth" in sensors)] * 3
    for k, (line, fields) in enumerate(rows):
        _check_index(path, line, fields[0], k)
        for c, (column, text) in enumerate(zip(columns, fields[1:], strict=True)):
            if wanted[c]:
                values[k, c] = _number(path, line, column, text)
        if k and values[k, 0] <= values[k - 1, 0]:
            problem = f"stamp {fields[1]} is not after the previous {rows[k - 1][1][1]}"
            raise DataError(path, problem, line=line)
    odom = se2(values[:, 1], values[:, 2], values[:, 3]) if "odometry" in sensors else None
    truth = se2(values[:, 4], values[:, 5], values[:, 6]) if "ground_truth" in sensors else None
    return values[:, 0], odom, truth


def _read_scans(folder: Path, n: int, beams: int, max_range: float) -> np.ndarray:
    path = folder / "scans.csv"
    rows = _read_table(path)
    ranges = np.zeros((len(rows), beams))
    for k, (line, fields) in enumerate(rows):
        if len(fields) != beams + 1:
            problem = f"expected {beams + 1} fields (index and {beams} ranges), got {len(fields)}"
            raise DataError(path, problem, line=line)
        _check_index(path, line, fields[0], k)
        for b, text in enumerate(fields[1:]):
            ranges[k, b] = _number(path, line, f"r{b}", text)
        if np.any(ranges[k] < 0) or np.any(ranges[k] > max_range):
            raise DataError(path, f"ranges outside [0, {max_range}]", line=line)
    if len(rows) != n:
        raise DataError(path, f"{len(rows)} scans for {n} frames")
    return ranges


def _read_loops(folder: Path, n: int) -> np.ndarray:
    path = folder / "loops.csv"
    truth = np.zeros((n, n), dtype=bool)
    for line, (query, match) in _read_table(path, ("query", "match")):
        q = int(_number(path, line, "query", query, integer=True))
        m = int(_number(path, line, "match", match, integer=True))
        if not (0 <= m < q < n):
            raise DataError(path, f"loop ({q}, {m}) out of range: need 0 <= match < query < {n}", line=line)
        truth[q, m] = True
    return truth


def dataset_problems(path: str | Path, max_images: int = 20) -> list[str]:
    """Every problem of a dataset folder, one line each (empty when it reads cleanly).

    Unlike ``read_dataset``, which stops at the first problem, each part (``dataset.json``,
    ``frames.csv``, ``scans.csv``, ``loops.csv``, the images) is checked on its own, and every
    image is decoded; at most ``max_images`` image problems are listed, then their count.
    """
    folder = Path(path)
    if not folder.is_dir():
        return [f"{folder}: " + ("dataset folder does not exist" if not folder.exists() else "not a folder")]
    try:
        meta = _read_meta(folder)
    except DataError as error:
        return [str(error)]
    problems: list[str] = []
    sensors = list(meta["sensors"])
    n = int(meta["frames"])
    try:
        stamps, _, _ = _read_frames(folder, sensors)
        if len(stamps) != n:
            problems.append(f"{folder / 'frames.csv'}: {len(stamps)} frames, dataset.json says {n}")
    except DataError as error:
        problems.append(str(error))
    checks = []
    if "scan" in sensors:
        checks.append(lambda: _read_scans(folder, n, len(meta["beam_angles"]), float(meta["max_range"])))
    if meta["loop_truth"]:
        checks.append(lambda: _read_loops(folder, n))
    for check in checks:
        try:
            check()
        except DataError as error:
            problems.append(str(error))
    if "image" in sensors:
        frames = FolderFrames(folder, meta, np.arange(n, dtype=float), None, None, None)
        bad = []
        for k in range(n):
            try:
                frames.load_image(k)
            except DataError as error:
                bad.append(str(error))
        names = {p.name for p in (folder / "images").glob("*.png")}
        extra = sorted(names - {_image_name(k) for k in range(n)})
        if extra:
            problems.append(f"{folder / 'images'}: {len(extra)} images beyond {n} frames, first {extra[0]}")
        problems += bad[:max_images]
        if len(bad) > max_images:
            problems.append(f"{folder / 'images'}: {len(bad) - max_images} more image problems")
    return problems


class FolderFrames(LazyFrames):
    """Frames of a dataset folder; each image is read from its PNG file when the frame is accessed.

    Raises ``DataError`` naming the image file when it cannot be decoded or has the wrong size.
    """

    def __init__(self, folder: Path, meta: dict, stamps: np.ndarray, odometry: np.ndarray | None,
                 truth: np.ndarray | None, ranges: np.ndarray | None) -> None:
        self._folder, self._meta = folder, meta
        self._stamps, self._odometry, self._truth, self._ranges = stamps, odometry, truth, ranges
        self._angles = None if ranges is None else np.asarray(meta["beam_angles"], dtype=float)

    def __len__(self) -> int:
        return len(self._stamps)

    def image_path(self, index: int) -> Path:
        """The PNG file of frame ``index``."""
        return self._folder / "images" / _image_name(index)

    def load_image(self, index: int) -> np.ndarray:
        """Decode the image of frame ``index``: (H, W, 3) RGB or (H, W) grey, uint8."""
        path = self.image_path(index)
        try:
            data = np.fromfile(path, dtype=np.uint8)
            image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED) if data.size else None
        except (OSError, cv2.error) as error:
            raise DataError(path, f"cannot read image: {error}") from None
        if image is None:
            raise DataError(path, "corrupt image: cannot be decoded as PNG")
        width, height = self._meta["image_size"]
        channels = self._meta.get("image_channels") or 3
        expected = (height, width) if channels == 1 else (height, width, 3)
        if image.shape != expected or image.dtype != np.uint8:
            raise DataError(path, f"image is {image.shape} {image.dtype}, dataset.json says {expected} uint8")
        return image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2RGB)

    def _frame(self, i: int) -> Frame:
        has_image = "image" in self._meta["sensors"]
        scan = None
        if self._ranges is not None:
            scan = LaserScan(self._ranges[i], self._angles, self._meta["max_range"])
        return Frame(
            index=i,
            stamp=float(self._stamps[i]),
            image=self.load_image(i) if has_image else None,
            camera=self._meta["camera"] if has_image else None,
            scan=scan,
            odometry=None if self._odometry is None else self._odometry[i],
            ground_truth=None if self._truth is None else self._truth[i],
        )


def read_dataset(path: str | Path, validate: bool = False) -> Sequence:
    """Read a dataset folder written by ``write_dataset``.

    Parameters
    ----------
    path : path-like
        The dataset folder.
    validate : bool
        Also decode every image now, so a corrupt image fails here rather than on access.

    Returns
    -------
    Sequence
        Lazy frames (images decoded on access); ``provenance`` is the written one plus
        ``path`` (the folder, resolved).

    Raises
    ------
    DataError
        Missing folder or file, bad JSON, truncated or non-numeric CSV line, NaN or inf,
        non-increasing stamps, out-of-range loop, missing or extra images, corrupt image.
    """
    folder = Path(path)
    if not folder.is_dir():
        raise DataError(folder, "dataset folder does not exist" if not folder.exists() else "not a folder")
    meta = _read_meta(folder)
    sensors = list(meta["sensors"])
    stamps, odometry, truth = _read_frames(folder, sensors)
    n = len(stamps)
    if meta["frames"] != n:
        raise DataError(folder / "frames.csv", f"{n} frames, dataset.json says {meta['frames']}")
    ranges = None
    if "scan" in sensors:
        ranges = _read_scans(folder, n, len(meta["beam_angles"]), float(meta["max_range"]))
    loop_truth = _read_loops(folder, n) if meta["loop_truth"] else None
    if "image" in sensors:
        images = folder / "images"
        names = sorted(p.name for p in images.glob("*.png")) if images.is_dir() else []
        if names != [_image_name(k) for k in range(n)]:
            missing = sorted(set(_image_name(k) for k in range(n)) - set(names))
            detail = f", first missing {missing[0]}" if missing else ""
            raise DataError(images, f"{len(names)} images for {n} frames{detail}")
    frames = FolderFrames(folder, meta, stamps, odometry, truth, ranges)
    if validate and "image" in sensors:
        for k in range(n):
            frames.load_image(k)
    provenance = dict(meta["provenance"])
    provenance["path"] = str(folder.resolve())
    return Sequence(name=str(meta["name"]), frames=frames, sensors=tuple(sensors), loop_truth=loop_truth,
                    provenance=provenance)
