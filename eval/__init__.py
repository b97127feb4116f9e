"""loopgraph eval package."""
