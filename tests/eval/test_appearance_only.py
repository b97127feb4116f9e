"""``process`` on images without odometry: the method's topological map, no metric outputs."""

import cv2
import networkx as nx
import pytest

from loopgraph.backend.topology import read_graphml
from loopgraph.eval.api import process
from loopgraph.eval.outputs import APPEARANCE_ONLY_FILES, OUTPUT_FILES
from loopgraph.frontend.datasets.synthetic import SyntheticConfig, render_panorama, route_poses
from loopgraph.frontend.errors import DataError

FIRST, REVISIT = 60, 20  # a stretch of the route, then its first 20 poses again


@pytest.fixture(scope="module")
def image_folder(tmp_path_factory):
    """80 small panoramas of the synthetic world, no poses: frames 60-79 revisit frames 0-19."""
    folder = tmp_path_factory.mktemp("panoramas")
    config = SyntheticConfig(seed=0, panorama_width=128, panorama_height=32)
    poses = route_poses(config)
    for k, index in enumerate([*range(FIRST), *range(REVISIT)]):
        image = render_panorama(config, poses[index])
        cv2.imwrite(str(folder / f"{k:06d}.png"), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    return folder


def test_appearance_only_run_writes_the_topological_map_and_no_metric_output(image_folder, tmp_path):
    from loopgraph.eval.recording import read_recording_summary
    from loopgraph.eval.recording_layout import TOPOLOGY

    out = tmp_path / "run"
    result = process(image_folder, method="hog", dataset_options={"camera": "equirectangular"},
                     config={"method": {"name": "hog", "exclusion_window": 30}}, out=out,
                     recording=True)  # fmt: skip
    written = {p.name for p in out.iterdir()}
    assert written == {OUTPUT_FILES[name] for name in APPEARANCE_ONLY_FILES} | {"recording.rrd"}
    assert result.run.appearance_only and result.metrics["appearance_only"] is True
    assert "ate_rmse_optimized" not in result.metrics
    topology = read_graphml(out / "topology.graphml")
    assert topology.graph.graph["coordinates"] == "layout"
    assert len(topology.place_of) == FIRST + REVISIT
    # the revisit's frames join the places of the frames they revisit
    revisited = [
        k for k in range(FIRST, FIRST + REVISIT) if topology.place_of[k] == topology.place_of[k - FIRST]
    ]
    assert len(revisited) >= REVISIT // 2, revisited
    assert nx.is_connected(topology.graph)
    assert result.metrics["loops_accepted"] >= REVISIT // 2
    assert TOPOLOGY in read_recording_summary(out / "recording.rrd")["entities"]


def test_a_method_without_a_map_still_needs_odometry(image_folder, tmp_path):
    with pytest.raises(DataError, match="has no odometry; method fs needs odometry"):
        process(image_folder, method="fs", dataset_options={"camera": "equirectangular"}, out=tmp_path / "x")
