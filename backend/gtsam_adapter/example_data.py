"""The data files the gtsam wheel ships (``gtsam/Data``): found here, the only place gtsam is imported."""

from __future__ import annotations

from pathlib import Path

import gtsam

__all__ = ["example_data_file"]


def example_data_file(name: str) -> Path:
    """Path of the file ``name`` (e.g. ``"sphere2500.txt"``) in the installed gtsam wheel's data folder.

    Raises
    ------
    FileNotFoundError
        When the wheel has no such file (one line, naming it).
    """
    try:
        return Path(gtsam.findExampleDataFile(name))
    except FileNotFoundError:  # gtsam's message does not say it is the wheel's data folder
        raise FileNotFoundError(f"{name}: not among the gtsam wheel's example data files") from None
