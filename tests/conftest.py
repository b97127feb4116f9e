"""Shared fixtures: where the real datasets live, and how their absence is handled."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from loopgraph.frontend.datasets.data_root import data_root


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The real-data folder; skips when it is missing, fails instead when ``CI=true``."""
    root = data_root()
    if not root.is_dir():
        message = f"real data folder {root} not found (set LOOPGRAPH_DATA)"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(message)
        pytest.skip(message)
    return root
