"""loopgraph frontend/methods package."""
