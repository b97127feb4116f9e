"""loopgraph frontend/datasets package."""
