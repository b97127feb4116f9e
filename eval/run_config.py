"""One typed run configuration: dataset, method, back end and outputs, read from and written to TOML.

A run's ``config.toml`` is ``dumps_run_config`` of the configuration it ran with, and
``load_run_config`` of that file is the same configuration, so ``loopgraph process --config
RUN/config.toml --out NEW`` repeats the run without naming the dataset again. The file::

    seed = 0                 # a record of the dataset's seed (read back into [dataset] if absent there)

    [dataset]                # DatasetConfig: source + the reader's options for that kind
    source = "synthetic"     # or the absolute path of a simulate folder / CARMEN log
    frames = 692             # SyntheticConfig fields; CARMEN: CarmenConfig (+ [dataset.noise])

    [method]                 # MethodConfig: name + the method's Config fields
    name = "fs"

    [filter]                 # FilterConfig: "none" (default, no table written) or "ds"
    name = "ds"              # + frontend.evidence.ds_filter.DsFilterConfig fields
    threshold = 0.9

    [backend]                # backend.config.BackendConfig
    robust = "gnc"

    [outputs]                # OutputConfig
    loop_tolerance = 0

    [detect]                 # eval.detect.DetectConfig (loopgraph detect's scoring)
    tolerance = 0

Every table is optional. An unknown table or key is a ``ConfigError`` naming it and the allowed
ones; so is a value the dataclass rejects.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from loopgraph.backend.config import BackendConfig
from loopgraph.eval.config_io import as_plain, dumps_toml, read_toml
from loopgraph.eval.detect import DetectConfig
from loopgraph.frontend.config import ConfigError, config_from_mapping
from loopgraph.frontend.datasets import DatasetConfig, dataset_config, dataset_kind
from loopgraph.frontend.errors import DataError

__all__ = [
    "RUN_TABLES",
    "FilterConfig",
    "MethodConfig",
    "OutputConfig",
    "RunConfig",
    "run_config_from_mapping",
    "load_run_config",
    "dumps_run_config",
    "with_overrides",
    "resolve_method",
]

RUN_TABLES = ("dataset", "method", "filter", "backend", "outputs", "detect")
FILTERS = ("none", "ds")
DEFAULT_METHOD = None  # chosen from the dataset's sensors (frontend.methods.default_method)


def _method_options(name: str, options: Any) -> Any:
    from loopgraph.frontend.methods import method_class

    cls = method_class(name).Config
    if isinstance(options, cls):
        return options
    return config_from_mapping(cls, options, "method")


@dataclass(frozen=True)
class MethodConfig:
    """The loop-closure method and its parameters.

    Attributes
    ----------
    name : str or None
        A name of ``frontend.methods.REGISTRY``; None: chosen from the dataset's sensors when the
        run starts (``fs`` on images, ``laser-bayes`` on scans only; ``resolve_method``).
    options : dataclass
        That method's ``Config``; a mapping (or None, the defaults) is built into it.
    """

    name: str | None = DEFAULT_METHOD
    options: Any = None

    def __post_init__(self) -> None:
        if self.name is None:
            if self.options:
                raise ConfigError("[method] options need a method name (method.name)")
            object.__setattr__(self, "options", None)
            return
        object.__setattr__(self, "options", _method_options(self.name, self.options))


def _filter_options(name: str, options: Any) -> Any:
    from loopgraph.frontend.evidence.ds_filter import DsFilterConfig

    if name not in FILTERS:
        raise ConfigError(f"unknown filter {name!r}; allowed in [filter] name: {', '.join(FILTERS)}")
    if name == "none":
        if options:
            keys = ", ".join(f"filter.{k}" for k in sorted(options))
            raise ConfigError(f"unknown key(s) {keys}; filter \"none\" takes no options")
        return None
    if isinstance(options, DsFilterConfig):
        return options
    return config_from_mapping(DsFilterConfig, options, "filter")


@dataclass(frozen=True)
class FilterConfig:
    """The stage between the method and the back end (``frontend.evidence.ds_filter``).

    Attributes
    ----------
    name : {"none", "ds"}
        ``"none"``: every hypothesis of the method reaches the back end; ``"ds"``: only those
        whose Dempster-Shafer support after neighbour evidence passes.
    options : DsFilterConfig or None
        The ``"ds"`` filter's parameters (a mapping is built into it); None for ``"none"``.
    """

    name: str = "none"
    options: Any = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "options", _filter_options(self.name, self.options))


@dataclass(frozen=True)
class OutputConfig:
    """What a run writes besides its fixed files.

    Attributes
    ----------
    loop_tolerance : int
        A kept loop counts as correct when the ground truth has a loop within this many frames
        of its match (``loop_precision`` / ``loop_recall`` of ``metrics.json``).
    recording : bool
        Also write a rerun recording (``recording.rrd`` in the run folder unless the caller
        names another file).
    """

    loop_tolerance: int = 0
    recording: bool = False

    def __post_init__(self) -> None:
        if (
            isinstance(self.loop_tolerance, bool)
            or not isinstance(self.loop_tolerance, int)
            or self.loop_tolerance < 0
        ):
            raise ValueError(f"loop_tolerance must be an integer >= 0, got {self.loop_tolerance!r}")
        if not isinstance(self.recording, bool):
            raise ValueError(f"recording must be true or false, got {self.recording!r}")


@dataclass(frozen=True)
class RunConfig:
    """Everything a ``process`` or ``detect`` run depends on (the seed is the dataset's).

    ``detect`` is read by ``loopgraph detect`` only (how its candidates are scored); ``backend``
    and ``outputs`` by ``loopgraph process`` only.
    """

    dataset: DatasetConfig = field(default_factory=DatasetConfig)
    method: MethodConfig = field(default_factory=MethodConfig)
    backend: BackendConfig = field(default_factory=BackendConfig)
    outputs: OutputConfig = field(default_factory=OutputConfig)
    detect: DetectConfig = field(default_factory=DetectConfig)
    filter: FilterConfig = field(default_factory=FilterConfig)

    @property
    def seed(self) -> int:
        """The seed of the run's random draws (the dataset's)."""
        return self.dataset.seed


def _table(data: Mapping[str, Any], name: str) -> dict[str, Any]:
    table = data.get(name, {})
    if not isinstance(table, Mapping):
        raise ConfigError(f"{name} must be a table ([{name}]), got {table!r}")
    return dict(table)


def run_config_from_mapping(data: Mapping[str, Any]) -> RunConfig:
    """The ``RunConfig`` of parsed TOML tables (see the module docstring)."""
    data = dict(data)
    seed = data.pop("seed", None)
    unknown = sorted(set(data) - set(RUN_TABLES))
    if unknown:
        raise ConfigError(
            f"unknown table(s) or key(s) {', '.join(unknown)}; allowed: seed, {', '.join(RUN_TABLES)}"
        )
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise ConfigError(f"seed must be an integer, got {seed!r}")
    dataset = _table(data, "dataset")
    source = dataset.pop("source", "synthetic")
    if not isinstance(source, str):
        raise ConfigError(f"dataset.source must be a string, got {source!r}")
    if seed is not None and dataset_kind(source) != "folder":
        if dataset.setdefault("seed", seed) != seed:
            raise ConfigError(f"seed = {seed} disagrees with dataset.seed = {dataset['seed']}")
    method = _table(data, "method")
    name = method.pop("name", DEFAULT_METHOD)
    loop_filter = _table(data, "filter")
    filter_name = loop_filter.pop("name", "none")
    return RunConfig(
        dataset=dataset_config(source, dataset),
        method=MethodConfig(name, method),
        backend=config_from_mapping(BackendConfig, _table(data, "backend"), "backend"),
        outputs=config_from_mapping(OutputConfig, _table(data, "outputs"), "outputs"),
        detect=config_from_mapping(DetectConfig, _table(data, "detect"), "detect"),
        filter=FilterConfig(filter_name, loop_filter),
    )


def load_run_config(path: str | Path) -> RunConfig:
    """Read a run configuration file; ``DataError`` naming the file and the bad key or value."""
    try:
        return run_config_from_mapping(read_toml(path))
    except ConfigError as exc:
        raise DataError(path, str(exc)) from None


def as_tables(config: RunConfig) -> dict[str, Any]:
    """The TOML tables of ``config`` (the inverse of ``run_config_from_mapping``)."""
    dataset: dict[str, Any] = {"source": config.dataset.source}
    if config.dataset.options is not None:
        dataset.update(as_plain(config.dataset.options))
    tables: dict[str, Any] = {}
    if config.dataset.kind != "folder":
        tables["seed"] = config.seed
    tables["dataset"] = dataset
    if config.method.name is not None:
        tables["method"] = {"name": config.method.name, **as_plain(config.method.options)}
    if config.filter.name != "none":  # the default leaves no [filter] table: old runs read the same
        tables["filter"] = {"name": config.filter.name, **as_plain(config.filter.options)}
    tables["backend"] = as_plain(config.backend)
    tables["outputs"] = as_plain(config.outputs)
    tables["detect"] = as_plain(config.detect)
    return tables


def dumps_run_config(config: RunConfig) -> str:
    """TOML text of ``config``; ``load_run_config`` of it gives ``config`` back."""
    header = "loopgraph run configuration: pass it back with `loopgraph process --config FILE --out DIR`"
    return dumps_toml(as_tables(config), header=header)


def resolve_method(config: RunConfig, sensors: tuple[str, ...]) -> RunConfig:
    """``config`` with its method named: the dataset's default (``default_method``) if it had none."""
    if config.method.name is not None:
        return config
    from loopgraph.frontend.methods import default_method

    return dataclasses.replace(config, method=MethodConfig(default_method(sensors)))


def with_overrides(
    config: RunConfig,
    *,
    dataset: str | Path | None = None,
    method: str | None = None,
    robust: str | None = None,
    dataset_options: Mapping[str, Any] | None = None,
) -> RunConfig:
    """``config`` with the command line's choices on top.

    Parameters
    ----------
    dataset : str or path, optional
        Another source; the config's dataset options carry over when the kind is the same.
    method : str, optional
        Another method; its options are kept only if it is the config's method.
    robust : str, optional
        The back end's robust option (``"pcm+NAME"`` allowed).
    dataset_options : mapping, optional
        Dataset options to set (``seed``, ``frames``, ``odometry``); keys the kind lacks are an
        error naming them.
    """
    current = config.dataset
    options = as_plain(current.options) if current.options is not None else {}
    if dataset is not None and dataset_kind(dataset) != current.kind:
        options = {}
    if dataset_options:
        options.update({k: v for k, v in dataset_options.items() if v is not None})
    source = current.source if dataset is None else str(dataset)
    new_dataset = dataset_config(source, options)
    new_method = config.method
    if method is not None and method != config.method.name:
        new_method = MethodConfig(method)
    backend = config.backend
    if robust is not None:
        # a new robust spelling replaces the old rejection + solver pair as a whole
        backend = dataclasses.replace(backend, robust=robust, rejection="none")
    return dataclasses.replace(config, dataset=new_dataset, method=new_method, backend=backend)
