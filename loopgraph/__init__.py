"""loopgraph: appearance-based loop closure, GTSAM pose-graph optimisation, topological maps.

The library API (the CLI ``loopgraph`` wraps it)::

    import loopgraph

    run = loopgraph.process("synthetic", method="fs", out="out/demo")   # or config="RUN/config.toml"
    print(run.metrics["ate_rmse_optimized"], run.out)
    found = loopgraph.detect("path/to/lip6_outdoor", method="fs", tolerance=10, min_gap=40)
    print(found.metrics["recall_at_100_precision"])
    solved = loopgraph.optimize("graph.g2o", robust="gnc")
    figures = loopgraph.evaluate("est.tum", "ref.tum", align="se3")

The layers are the subpackages ``loopgraph.frontend`` (sensor side), ``loopgraph.backend``
(pose graph, GTSAM, topology, pipeline) and ``loopgraph.eval`` (metrics, outputs, recorder,
CLI). Attributes load on first use, so ``import loopgraph.frontend`` stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"
__all__ = [
    "process",
    "optimize",
    "evaluate",
    "RunConfig",
    "load_run_config",
    "ProcessResult",
    "OptimizeResult",
]

_EXPORTS = {
    "process": "loopgraph.eval.api",
    "detect": "loopgraph.eval.api",
    "DetectResult": "loopgraph.eval.api",
    "optimize": "loopgraph.eval.api",
    "evaluate": "loopgraph.eval.api",
    "ProcessResult": "loopgraph.eval.api",
    "OptimizeResult": "loopgraph.eval.api",
    "RunConfig": "loopgraph.eval.run_config",
    "load_run_config": "loopgraph.eval.run_config",
}


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'loopgraph' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + list(_EXPORTS))
