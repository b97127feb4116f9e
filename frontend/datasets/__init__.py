"""Dataset readers and the synthetic world; ``DatasetConfig`` names one, ``open_dataset`` reads it.

A dataset is given by its *source*: ``"synthetic"`` (the embedded world), a dataset folder
written by ``loopgraph simulate``, a CARMEN log (``.log`` / ``.log.gz``), the Lip6 Outdoor folder
or a plain folder of images. Its options are the config dataclass of that kind
(``SyntheticConfig``, ``CarmenConfig``, ``Lip6Config``, ``ImageFolderConfig``; a ``simulate``
folder takes none), so a ``[dataset]`` table of a run configuration is ``source`` plus that
dataclass's fields.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from loopgraph.frontend.config import ConfigError, config_from_mapping
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.types import Sequence

__all__ = [
    "DATASET_KINDS",
    "DatasetConfig",
    "Lip6Config",
    "ImageFolderConfig",
    "dataset_kind",
    "dataset_config",
    "open_dataset",
    "load_sequence",
]

DATASET_KINDS = ("synthetic", "folder", "carmen", "lip6-outdoor", "image-folder")


@dataclass(frozen=True)
class Lip6Config:
    """Options of the Lip6 Outdoor reader.

    Attributes
    ----------
    truth : {"angeli", "tsintotas", "none"}
        Loop ground truth: the authors' original or Tsintotas' looser superset.
    """

    truth: str = "angeli"

    def __post_init__(self) -> None:
        if self.truth not in ("angeli", "tsintotas", "none"):
            raise ValueError(f"truth must be angeli, tsintotas or none, got {self.truth!r}")


@dataclass(frozen=True)
class ImageFolderConfig:
    """Options of a plain image folder (``frontend.datasets.images.read_image_folder``).

    Attributes
    ----------
    camera : str
        Camera model of every image (``frontend.types.CAMERA_MODELS``).
    csv : str
        Per-image timestamps and poses (empty: none).
    loop_truth : str
        ``.mat`` loop matrix or ``query,match`` pair list (empty: none).
    """

    camera: str = "pinhole"
    csv: str = ""
    loop_truth: str = ""

    def __post_init__(self) -> None:
        from loopgraph.frontend.types import CAMERA_MODELS

        if self.camera not in CAMERA_MODELS:
            raise ValueError(f"camera must be one of {', '.join(CAMERA_MODELS)}, got {self.camera!r}")
        # absolute, so that a run's config.toml works from any folder
        for name in ("csv", "loop_truth"):
            if getattr(self, name):
                object.__setattr__(self, name, str(Path(getattr(self, name)).expanduser().resolve()))


def dataset_kind(source: str | Path) -> str:
    """The kind of ``source`` (one of ``DATASET_KINDS``), by its name and, for folders, contents.

    A folder that does not exist (or holds nothing known) counts as a ``simulate`` folder, whose
    reader then names the problem.
    """
    if str(source) == "synthetic":
        return "synthetic"
    if str(source).endswith((".log", ".log.gz")):
        return "carmen"
    from loopgraph.frontend.datasets.inspect import detect_kind

    path = Path(source)
    kind = detect_kind(path) if path.is_dir() else None
    return kind if kind in ("lip6-outdoor", "image-folder") else "folder"


def _options_type(kind: str) -> type | None:
    if kind == "synthetic":
        from loopgraph.frontend.datasets.synthetic import SyntheticConfig

        return SyntheticConfig
    if kind == "carmen":
        from loopgraph.frontend.datasets.carmen_sequence import CarmenConfig

        return CarmenConfig
    return {"lip6-outdoor": Lip6Config, "image-folder": ImageFolderConfig}.get(kind)


@dataclass(frozen=True)
class DatasetConfig:
    """Which dataset a run reads, and how.

    Attributes
    ----------
    source : str
        ``"synthetic"``, or the path of a ``simulate`` folder or a CARMEN log (absolute once
        resolved by ``dataset_config``, so that a run's ``config.toml`` works from anywhere).
    options : SyntheticConfig or CarmenConfig or None
        The reader's options for this kind of source (None for a folder).
    kind : str
        One of ``DATASET_KINDS`` (derived from ``source``).
    """

    source: str = "synthetic"
    options: Any = None
    # One of DATASET_KINDS; told once here (it may look inside a folder), not on every use.
    kind: str = field(init=False, repr=False, compare=False)

    @property
    def seed(self) -> int:
        """The seed of the dataset's random draws (0 when it has none)."""
        return int(getattr(self.options, "seed", 0))

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", dataset_kind(self.source))
        expected = _options_type(self.kind)
        if expected is None and self.options is not None:
            raise ConfigError(f"[dataset] a dataset folder takes no options, got {self.options!r}")
        if expected is not None and not isinstance(self.options, expected):
            object.__setattr__(self, "options", config_from_mapping(expected, None, "dataset"))


def dataset_config(source: str | Path = "synthetic", options: dict[str, Any] | None = None) -> DatasetConfig:
    """The ``DatasetConfig`` of ``source`` with ``options`` (a ``[dataset]`` table without ``source``).

    Raises
    ------
    ConfigError
        An option the source's kind does not have (naming the key and the allowed ones).
    """
    kind = dataset_kind(source)
    source = "synthetic" if kind == "synthetic" else str(Path(source).expanduser().resolve())
    options_type = _options_type(kind)
    if options_type is None:
        if options:
            raise ConfigError(
                f"unknown key(s) {', '.join(f'dataset.{k}' for k in sorted(options))}; "
                "a dataset folder takes no options (allowed in [dataset]: source)"
            )
        return DatasetConfig(source, None)
    return DatasetConfig(source, config_from_mapping(options_type, options, "dataset"))


def open_dataset(config: DatasetConfig) -> Sequence:
    """Read (or generate) the dataset ``config`` names.

    Raises
    ------
    DataError
        The source does not exist or is not a dataset (naming the path).
    """
    if config.kind == "synthetic":
        from loopgraph.frontend.datasets.synthetic import generate

        return generate(config.options)
    path = Path(config.source)
    if not path.exists():
        raise DataError(path, "no such dataset folder or file")
    if config.kind == "carmen" and path.is_file():
        from loopgraph.frontend.datasets.carmen_sequence import carmen_sequence, with_loop_truth

        opts = config.options
        noise = opts.noise if opts.odometry == "reference+noise" else None
        return with_loop_truth(
            carmen_sequence(path, odometry=opts.odometry, noise=noise, seed=opts.seed, fov=opts.fov)
        )
    if config.kind == "lip6-outdoor":
        from loopgraph.frontend.datasets.images import read_lip6_outdoor

        truth = config.options.truth
        return read_lip6_outdoor(path, truth=None if truth == "none" else truth)
    if config.kind == "image-folder":
        from loopgraph.frontend.datasets.images import read_image_folder

        opts = config.options
        return read_image_folder(
            path,
            camera=opts.camera,
            csv=Path(opts.csv) if opts.csv else None,
            loop_truth=Path(opts.loop_truth) if opts.loop_truth else None,
        )
    if path.is_dir():
        from loopgraph.frontend.datasets.folder import read_dataset

        return read_dataset(path)
    raise DataError(path, "not a dataset: expected a folder written by 'loopgraph simulate' or a CARMEN log")


def load_sequence(spec: str | Path, options: dict[str, Any] | None = None) -> tuple[Sequence, DatasetConfig]:
    """``open_dataset(dataset_config(spec, options))`` and the config it used."""
    config = dataset_config(spec, options)
    return open_dataset(config), config
