"""Run configuration at the edge: TOML in (stdlib ``tomllib``), TOML out (a small writer).

A config file has up to three tables, each optional: ``[dataset]`` (options of the dataset
reader, e.g. the synthetic world's), ``[method]`` (``name`` plus that method's options) and
``[backend]`` (``backend.pipeline.BackendConfig`` fields). Unknown tables are an error; unknown
keys inside a table are rejected by the dataclass the table is built into.

A run's written ``config.toml`` reads back as its own config: its top-level ``seed`` (the
record of the run's seed) becomes the dataset's seed unless ``[dataset]`` sets one, and the
dataset's ``kind`` and ``path`` entries, which only record what was read, are dropped.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from loopgraph.frontend.errors import DataError

__all__ = ["CONFIG_TABLES", "load_config", "dumps_toml", "as_plain"]

CONFIG_TABLES = ("dataset", "method", "backend")
_RECORD_ONLY = ("kind", "path")  # [dataset] entries that describe a run, not options


def load_config(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a run config; ``DataError`` naming the file on a missing file, bad TOML or table."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DataError(path, "config file not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise DataError(path, f"not valid TOML: {exc}") from None
    seed = data.pop("seed", None)
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)):
        raise DataError(path, f"seed must be an integer, got {seed!r}")
    unknown = sorted(set(data) - set(CONFIG_TABLES))
    if unknown:
        raise DataError(path, f"unknown table(s) or key(s) {unknown}; known: seed, {list(CONFIG_TABLES)}")
    for name, table in data.items():
        if not isinstance(table, dict):
            raise DataError(path, f"{name} must be a table")
    config = {name: dict(data.get(name, {})) for name in CONFIG_TABLES}
    for key in _RECORD_ONLY:
        config["dataset"].pop(key, None)
    if seed is not None:
        config["dataset"].setdefault("seed", seed)
    return config


def as_plain(value: Any) -> Any:
    """Dataclasses to dicts, tuples to lists, recursively (for TOML and JSON output)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: as_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): as_plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [as_plain(v) for v in value]
    return value


def _scalar(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
        return f'"{escaped}"'
    if isinstance(value, list):
        return "[" + ", ".join(_scalar(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def dumps_toml(data: Mapping[str, Any]) -> str:
    """TOML text of a mapping of scalars, lists and (one level of nested) tables.

    ``None`` values are written as comments, since TOML has no null; reading the file back
    then leaves those options at their defaults, which is what None means here.
    """
    data = as_plain(data)
    lines: list[str] = []
    tables = {k: v for k, v in data.items() if isinstance(v, dict)}
    for key, value in data.items():
        if not isinstance(value, dict):
            lines.append(f"{key} = {_scalar(value)}" if value is not None else f"# {key} = (none)")
    for name, table in tables.items():
        lines.append("")
        lines.append(f"[{name}]")
        for key, value in table.items():
            if isinstance(value, dict):
                raise TypeError(f"table {name}.{key}: only one level of nesting is supported")
            lines.append(f"{key} = {_scalar(value)}" if value is not None else f"# {key} = (none)")
    return "\n".join(lines).lstrip("\n") + "\n"
