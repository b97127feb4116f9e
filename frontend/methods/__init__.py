"""Loop-closure methods behind one interface, found by name in an explicit registry.

Each entry maps a method name to ``"module:Class"``; the module is imported on first use so
that importing the package stays cheap.
"""

from __future__ import annotations

import importlib
from typing import Any

from loopgraph.frontend.methods.base import LoopClosureMethod, config_from_mapping

__all__ = [
    "REGISTRY",
    "default_method",
    "FUSION_SEPARATOR",
    "method_spelling",
    "LoopClosureMethod",
    "method_class",
    "make_method",
    "config_from_mapping",
]

REGISTRY: dict[str, str] = {
    "appearance": "loopgraph.frontend.methods.fusion:AppearanceMethod",
    "appearance-map": "loopgraph.frontend.methods.appearance_map:AppearanceMapMethod",
    "fusion": "loopgraph.frontend.methods.fusion:FusionMethod",
    "gist": "loopgraph.frontend.methods.appearance_map:GistMapMethod",
    "hog": "loopgraph.frontend.methods.appearance_map:HogMapMethod",
    "ds-cluster": "loopgraph.frontend.methods.ds_cluster:DsClusterMethod",
    "fs": "loopgraph.frontend.methods.fourier_signature:FourierSignatureMethod",
    "laser-bayes": "loopgraph.frontend.methods.laser_bayes:LaserBayesMethod",
    "sphere-tsidf": "loopgraph.frontend.methods.sphere_tsidf:SphereTsidfMethod",
    "bovw-tfidf": "loopgraph.frontend.methods.sphere_tsidf:BovwTfidfMethod",
}


FUSION_SEPARATOR = "+"


def method_spelling(name: str) -> tuple[str, dict[str, Any]]:
    """A method name as written and the options it implies: ``"a+b"`` is ``fusion`` of ``a`` and ``b``.

    Returns ``(registered name, options)``; options are empty unless the name lists members.
    """
    if FUSION_SEPARATOR not in name:
        return name, {}
    members = [part.strip() for part in name.split(FUSION_SEPARATOR)]
    if any(not part for part in members):
        raise ValueError(f"method {name!r}: an empty name between {FUSION_SEPARATOR!r}")
    return "fusion", {"methods": members}


def default_method(sensors: tuple[str, ...] | list[str]) -> str:
    """The method a dataset gets when none is named: ``appearance`` on images, ``laser-bayes`` on scans."""
    if "image" in sensors:
        return "appearance"
    if "scan" in sensors:
        return "laser-bayes"
    raise ValueError(f"no loop-closure method works on a dataset with sensors {tuple(sensors)}")


def method_class(name: str) -> type:
    """The class registered under ``name``; ``ValueError`` listing the names if unknown."""
    try:
        target = REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; available: {', '.join(sorted(REGISTRY))}") from None
    module, cls = target.split(":")
    return getattr(importlib.import_module(module), cls)


def make_method(name: str, options: Any = None) -> LoopClosureMethod:
    """Instantiate method ``name`` (``"a+b"``: ``fusion``, see ``method_spelling``) with ``options``:
    its ``Config``, or a mapping built into one."""
    name, implied = method_spelling(name)
    cls = method_class(name)
    if isinstance(options, cls.Config):
        return cls(options)
    return cls(config_from_mapping(cls.Config, {**implied, **dict(options or {})}, "method"))
