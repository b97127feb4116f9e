"""Dataset readers and the synthetic world; ``load_sequence`` picks one from a path or name."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from frontend.config import config_from_mapping
from frontend.errors import DataError
from frontend.types import Sequence

__all__ = ["load_sequence"]


def load_sequence(
    spec: str | Path, options: dict[str, Any] | None = None
) -> tuple[Sequence, dict[str, Any]]:
    """Open the dataset named by ``spec``.

    Parameters
    ----------
    spec : str or path
        ``"synthetic"`` for the embedded world, or a dataset folder written by
        ``frontend.datasets.folder.write_dataset`` (``loopgraph simulate``).
    options : dict
        Reader options: ``SyntheticConfig`` fields for the synthetic world; none for folders.

    Returns
    -------
    sequence : Sequence
    effective : dict
        The options in force, for the run's ``config.toml``.
    """
    options = dict(options or {})
    if str(spec) == "synthetic":
        from frontend.datasets.synthetic import SyntheticConfig, generate

        config = config_from_mapping(SyntheticConfig, options)
        return generate(config), {"kind": "synthetic", **dataclasses.asdict(config)}
    path = Path(spec)
    if not path.exists():
        raise DataError(path, "no such dataset folder or file")
    if options:
        raise DataError(path, f"options {sorted(options)} apply only to the synthetic world")
    if path.is_dir():
        from frontend.datasets.folder import read_dataset

        return read_dataset(path), {"kind": "folder", "path": str(path.resolve())}
    raise DataError(path, "not a dataset folder (expected a folder written by 'loopgraph simulate')")
