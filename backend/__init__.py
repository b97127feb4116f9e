"""loopgraph backend package."""
