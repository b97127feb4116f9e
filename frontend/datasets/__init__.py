"""Dataset readers and the synthetic world; ``DatasetConfig`` names one, ``open_dataset`` reads it.

A dataset is given by its *source*: ``"synthetic"`` (the embedded world), a dataset folder
written by ``loopgraph simulate`` or a CARMEN log (``.log`` / ``.log.gz``). Its options are the
config dataclass of that kind (``SyntheticConfig``, ``CarmenConfig``; folders take none), so a
``[dataset]`` table of a run configuration is ``source`` plus that dataclass's fields.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from loopgraph.frontend.config import ConfigError, config_from_mapping
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.types import Sequence

__all__ = [
    "DATASET_KINDS",
    "DatasetConfig",
    "dataset_kind",
    "dataset_config",
    "open_dataset",
    "load_sequence",
]

DATASET_KINDS = ("synthetic", "folder", "carmen")


def dataset_kind(source: str | Path) -> str:
    """``"synthetic"``, ``"carmen"`` or ``"folder"`` by the source's name (not checked on disk)."""
    if str(source) == "synthetic":
        return "synthetic"
    if str(source).endswith((".log", ".log.gz")):
        return "carmen"
    return "folder"


def _options_type(kind: str) -> type | None:
    if kind == "synthetic":
        from loopgraph.frontend.datasets.synthetic import SyntheticConfig

        return SyntheticConfig
    if kind == "carmen":
        from loopgraph.frontend.datasets.carmen_sequence import CarmenConfig

        return CarmenConfig
    return None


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
    """

    source: str = "synthetic"
    options: Any = None

    @property
    def kind(self) -> str:
        """``"synthetic"``, ``"carmen"`` or ``"folder"``."""
        return dataset_kind(self.source)

    @property
    def seed(self) -> int:
        """The seed of the dataset's random draws (0 when it has none)."""
        return int(getattr(self.options, "seed", 0))

    def __post_init__(self) -> None:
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
    if path.is_dir():
        from loopgraph.frontend.datasets.folder import read_dataset

        return read_dataset(path)
    raise DataError(path, "not a dataset: expected a folder written by 'loopgraph simulate' or a CARMEN log")


def load_sequence(spec: str | Path, options: dict[str, Any] | None = None) -> tuple[Sequence, DatasetConfig]:
    """``open_dataset(dataset_config(spec, options))`` and the config it used."""
    config = dataset_config(spec, options)
    return open_dataset(config), config
