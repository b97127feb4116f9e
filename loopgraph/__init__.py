"""loopgraph: appearance-based loop closure, GTSAM pose-graph optimisation, topological maps."""

__version__ = "0.1.0"
