"""Dataset readers and the synthetic world; ``load_sequence`` picks one from a path or name."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from loopgraph.frontend.config import config_from_mapping
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.types import Sequence

__all__ = ["load_sequence"]


def load_sequence(
    spec: str | Path, options: dict[str, Any] | None = None
) -> tuple[Sequence, dict[str, Any]]:
    """Open the dataset named by ``spec``.

    Parameters
    ----------
    spec : str or path
        ``"synthetic"`` for the embedded world, a dataset folder written by
        ``frontend.datasets.folder.write_dataset`` (``loopgraph simulate``), or a CARMEN log
        (``.log`` / ``.log.gz``).
    options : dict
        Reader options: ``SyntheticConfig`` fields for the synthetic world; for CARMEN logs
        ``odometry`` (``"log"``, ``"log-increments"`` or ``"reference+noise"``), ``seed``,
        ``fov`` and ``noise_<field>`` for each ``OdometryNoise`` field; none for folders.

    Returns
    -------
    sequence : Sequence
    effective : dict
        The options in force, for the run's ``config.toml``.
    """
    options = dict(options or {})
    if str(spec) == "synthetic":
        from loopgraph.frontend.datasets.synthetic import SyntheticConfig, generate

        config = config_from_mapping(SyntheticConfig, options)
        return generate(config), {"kind": "synthetic", **dataclasses.asdict(config)}
    path = Path(spec)
    if not path.exists():
        raise DataError(path, "no such dataset folder or file")
    if path.is_file() and path.name.endswith((".log", ".log.gz")):
        return _load_carmen(path, options)
    if options:
        raise DataError(path, f"options {sorted(options)} do not apply to a dataset folder")
    if path.is_dir():
        from loopgraph.frontend.datasets.folder import read_dataset

        return read_dataset(path), {"kind": "folder", "path": str(path.resolve())}
    raise DataError(path, "not a dataset: expected a folder written by 'loopgraph simulate' or a CARMEN log")


def _load_carmen(path: Path, options: dict[str, Any]) -> tuple[Sequence, dict[str, Any]]:
    from loopgraph.frontend.datasets.carmen_sequence import carmen_sequence, with_loop_truth
    from loopgraph.frontend.datasets.odometry_noise import OdometryNoise

    noise_keys = [k for k in options if k.startswith("noise_")]
    noise_options = {k.removeprefix("noise_"): options.pop(k) for k in noise_keys}
    odometry = options.pop("odometry", "log")
    seed = int(options.pop("seed", 0))
    fov = options.pop("fov", None)
    if options:
        known = "odometry, seed, fov, noise_*"
        raise DataError(path, f"unknown CARMEN option(s) {sorted(options)}; known: {known}")
    noise = config_from_mapping(OdometryNoise, noise_options) if odometry == "reference+noise" else None
    if noise_options and noise is None:
        raise DataError(path, "noise_* options apply only with odometry = \"reference+noise\"")
    sequence = with_loop_truth(carmen_sequence(path, odometry=odometry, noise=noise, seed=seed, fov=fov))
    effective: dict[str, Any] = {"kind": "carmen", "path": str(path.resolve()), "odometry": odometry}
    effective["seed"] = seed
    if fov is not None:
        effective["fov"] = fov
    if noise is not None:
        effective.update({f"noise_{k}": v for k, v in dataclasses.asdict(noise).items()})
    return sequence, effective
