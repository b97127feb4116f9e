"""Imported by each worker of the sweep's local cluster as it starts (Dask's worker preload).

It imports what every cell runs (the job kinds, the pipeline, the GTSAM adapter, OpenCV), so
that a worker's first cell does not pay those imports; the cluster starts while the driver is
still expanding the spec (``eval.sweep.runner``), so the imports overlap with that work.
"""

import loopgraph.backend.gtsam_adapter  # noqa: F401
import loopgraph.eval.api  # noqa: F401
import loopgraph.eval.run_config  # noqa: F401
import loopgraph.eval.sweep.execute  # noqa: F401
import loopgraph.eval.sweep.jobs  # noqa: F401
