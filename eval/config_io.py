"""TOML at the edge: read a file into plain tables (stdlib ``tomllib``), write tables back.

The typed run configuration that these tables become is ``eval.run_config``.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from loopgraph.frontend.config import as_plain
from loopgraph.frontend.errors import DataError

__all__ = ["read_toml", "dumps_toml", "as_plain", "json_text"]


def _finite(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Mapping):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


def json_text(value: Any, indent: int | None = 2, sort_keys: bool = True) -> str:
    """Strict JSON of ``value`` (dataclasses, numpy scalars and tuples made plain): NaN and
    infinities become ``null``, never the bare ``NaN`` that JSON readers reject."""
    import json

    plain = _finite(as_plain(value))
    return json.dumps(plain, indent=indent, sort_keys=sort_keys, allow_nan=False, default=_numpy) + "\n"


def _numpy(value: Any) -> Any:
    import numpy as np

    if isinstance(value, np.generic):
        item = value.item()
        return None if isinstance(item, float) and not math.isfinite(item) else item
    if isinstance(value, np.ndarray):
        return _finite(value.tolist())
    raise TypeError(f"cannot write {type(value).__name__} to JSON")


def read_toml(path: str | Path) -> dict[str, Any]:
    """The tables of a TOML file; ``DataError`` naming the file if missing or not valid TOML."""
    path = Path(path)
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DataError(path, "config file not found") from None
    except IsADirectoryError:
        raise DataError(path, "is a folder, expected a TOML file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise DataError(path, f"not valid TOML: {exc}") from None


def _key(key: str) -> str:
    """A TOML key: bare when it can be, else quoted (a dotted run-configuration key stays one key)."""
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else _scalar(key)


def _scalar(value: Any) -> str:
    if isinstance(value, Mapping):  # an inline table (in a list: a sweep's dataset entries)
        return "{ " + ", ".join(f"{_key(k)} = {_scalar(v)}" for k, v in value.items() if v is not None) + " }"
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


def _table(lines: list[str], name: str | None, table: Mapping[str, Any]) -> None:
    """Append ``table``'s scalars under ``[name]``, then its sub-tables as ``[name.key]``."""
    if name is not None:
        lines += ["", f"[{name}]"]
    for key, value in table.items():
        if isinstance(value, Mapping):
            continue
        # TOML has no null: None is written as a comment, and reads back as the default.
        lines.append(f"{_key(key)} = {_scalar(value)}" if value is not None else f"# {key} = (none)")
    for key, value in table.items():
        if isinstance(value, Mapping):
            _table(lines, _key(key) if name is None else f"{name}.{_key(key)}", value)


def dumps_toml(data: Mapping[str, Any], header: str = "") -> str:
    """TOML text of nested mappings of scalars and lists; ``header`` lines become comments.

    Keys that are not bare (``"outliers.count"``) are quoted; mappings inside lists are written
    as inline tables.

    ``None`` values are written as comments, since TOML has no null; reading the file back
    then leaves those options at their defaults, which is what None means here.
    """
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    _table(lines, None, as_plain(data))
    return "\n".join(lines).lstrip("\n") + "\n"
