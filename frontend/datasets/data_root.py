"""Where the real datasets live: one lookup for tests, benchmarks and the CLI.

``$LOOPGRAPH_DATA`` when set, else ``../shared/data`` beside the checkout this package was
installed from (an editable install) or beside the working directory.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["data_root"]

# frontend/datasets/data_root.py -> the checkout (or site-packages/loopgraph for a wheel)
_CHECKOUT = Path(__file__).resolve().parents[2]


def data_root(override: str | Path | None = None) -> Path:
    """The data root: ``override`` if given, else ``$LOOPGRAPH_DATA``, else ``../shared/data``.

    The default is looked for beside the checkout first, then beside the working directory;
    the path is returned whether or not it exists (callers decide how absence is handled).
    """
    if override is not None:
        return Path(override)
    if os.environ.get("LOOPGRAPH_DATA"):
        return Path(os.environ["LOOPGRAPH_DATA"])
    for base in (_CHECKOUT, Path.cwd()):
        candidate = base.parent / "shared" / "data"
        if candidate.is_dir():
            return candidate
    return _CHECKOUT.parent / "shared" / "data"
