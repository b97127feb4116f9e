"""Frozen config dataclasses built from plain mappings (TOML tables, CLI options), and back.

One rule for every stage's config: a mapping's keys must be the dataclass's field names (an
unknown key is a ``ValueError`` naming it, where it was found, and the allowed keys); a field
whose type is itself a config dataclass takes a nested mapping; lists become tuples so that the
result stays hashable. ``as_plain`` is the inverse (dataclasses to dicts).
"""

from __future__ import annotations

import dataclasses
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

__all__ = ["ConfigError", "config_from_mapping", "as_plain", "nested_config_type"]

ConfigT = TypeVar("ConfigT")


class ConfigError(ValueError):
    """A configuration key or value is not allowed; the message names the key."""


def nested_config_type(cls: type, name: str) -> type | None:
    """The dataclass type of field ``name`` of ``cls`` if it is one (``X`` or ``X | None``)."""
    hints = typing.get_type_hints(cls)
    hint = hints.get(name)
    for candidate in (hint, *typing.get_args(hint)):
        if isinstance(candidate, type) and dataclasses.is_dataclass(candidate):
            return candidate
    return None


def config_from_mapping(
    cls: type[ConfigT], options: Mapping[str, Any] | None, where: str | None = None
) -> ConfigT:
    """Build the frozen config dataclass ``cls`` from a mapping; unknown keys are an error.

    Parameters
    ----------
    cls : dataclass type
    options : mapping or None
        Field values; a nested config dataclass field takes a mapping (or an instance).
    where : str, optional
        Dotted name of the table, for messages (``"backend"``); default the class name.

    Raises
    ------
    ConfigError
        An unknown key (naming it and the allowed keys) or a value the dataclass rejects.
    """
    where = where or cls.__name__
    options = dict(options or {})
    names = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
    unknown = sorted(set(options) - set(names))
    if unknown:
        keys = ", ".join(f"{where}.{k}" for k in unknown)
        raise ConfigError(f"unknown key(s) {keys}; allowed in [{where}]: {', '.join(names)}")
    built: dict[str, Any] = {}
    for key, value in options.items():
        nested = nested_config_type(cls, key)
        if nested is not None and isinstance(value, Mapping):
            value = config_from_mapping(nested, value, f"{where}.{key}")
        elif isinstance(value, list):
            value = tuple(value)
        built[key] = value
    try:
        return cls(**built)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"[{where}]: {exc}") from None


def as_plain(value: Any) -> Any:
    """Dataclasses to dicts, tuples to lists, recursively (for TOML and JSON output)."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: as_plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): as_plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [as_plain(v) for v in value]
    return value
