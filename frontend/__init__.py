"""loopgraph frontend package."""
