"""Frozen config dataclasses built from plain mappings (TOML tables, CLI options)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any, TypeVar

__all__ = ["config_from_mapping"]

ConfigT = TypeVar("ConfigT")


def config_from_mapping(cls: type[ConfigT], options: Mapping[str, Any] | None) -> ConfigT:
    """Build the frozen config dataclass ``cls`` from a mapping; unknown keys are an error.

    Lists become tuples so that the result stays hashable.
    """
    options = dict(options or {})
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(options) - names)
    if unknown:
        raise ValueError(
            f"unknown option(s) for {cls.__name__}: {', '.join(unknown)}; known: {sorted(names)}"
        )
    options = {k: tuple(v) if isinstance(v, list) else v for k, v in options.items()}
    return cls(**options)
