"""The rerun recorder, driven by hand and checked by reading the .rrd back."""

from __future__ import annotations

import gc
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import cv2
import networkx as nx
import numpy as np
import pytest
import rerun as rr

from loopgraph.backend.pose_graph import OptimizationResult, build_pose_graph
from loopgraph.eval import recording, recording_layout
from loopgraph.frontend.errors import DataError
from loopgraph.frontend.geometry import relative, se2
from loopgraph.frontend.types import Frame, LoopDetection, LoopHypothesis, Sequence

N_FRAMES = 20
THRESHOLD = 0.6
REPO = Path(__file__).resolve().parents[2]
STRIPS = "LineStrips2D:strips"


@dataclass(frozen=True)
class _Topology:
    """Duck-typed stand-in for backend.topology.TopologicalMap."""

    graph: nx.Graph
    place_of: np.ndarray


def _frames() -> list[Frame]:
    rng = np.random.default_rng(0)
    angle = np.linspace(0.0, 2.0 * np.pi, N_FRAMES, endpoint=False)
    truth = se2(5 * np.cos(angle), 5 * np.sin(angle), angle + np.pi / 2)
    odometry = truth @ se2(0.0, 0.0, 0.01)
    return [
        Frame(
            index=k,
            stamp=0.5 * k,
            image=rng.integers(0, 256, (12, 24, 3), dtype=np.uint8),
            camera="equirectangular",
            odometry=odometry[k],
            ground_truth=truth[k],
        )
        for k in range(N_FRAMES)
    ]


def _hypothesis(frames: list[Frame], query: int, match: int, score: float) -> LoopHypothesis:
    T = relative(frames[match].odometry, frames[query].odometry)
    return LoopHypothesis(query, match, score, "fake", T_match_query=T, information=np.eye(3) * 100.0)


def _topology() -> _Topology:
    graph = nx.Graph()
    for p, (x, y) in enumerate([(0.0, 0.0), (3.0, 0.0), (3.0, 3.0), (0.0, 3.0)]):
        graph.add_node(p, members=(p, p + 4), representative=p, x=x, y=y, theta=0.0, loops=p % 2)
    graph.add_edge(0, 1, kind="traversal")
    graph.add_edge(1, 2, kind="traversal")
    graph.add_edge(2, 3, kind="traversal")
    graph.add_edge(3, 0, kind="loop")
    return _Topology(graph, np.arange(N_FRAMES) % 4)


def _run(path, frames=None, **kwargs) -> None:
    """A whole fake run: frames, detections, a solve with 2 accepted and 1 rejected loop, a map."""
    frames = frames or _frames()
    recorder = recording.RerunRecorder(path, **kwargs)
    recorder.on_start(Sequence("fake-run", frames), {"seed": 0, "method": {"min_score": THRESHOLD}})
    loops = [_hypothesis(frames, q, m, s) for q, m, s in ((15, 1, 0.9), (17, 3, 0.4), (19, 8, 0.7))]
    decided_at = {15: 15, 17: 18, 19: 19}  # the loop of query 17 is accepted late, at frame 18
    for frame in frames:
        recorder.on_frame(frame, frame.odometry)
        accepted = tuple(h for h in loops if h.query == frame.index == decided_at[h.query])
        late = tuple(h for h in loops if h.query < frame.index == decided_at[h.query])
        if frame.index >= 10:
            candidates = (*accepted, LoopHypothesis(frame.index, 0, 0.1, "fake"))
            recorder.on_detection(LoopDetection(frame.index, candidates, accepted, late_accepted=late))
    odometry = np.stack([f.odometry for f in frames])
    graph = build_pose_graph(odometry, np.array([0.1, 0.1, 0.01]), loops, np.array([f.stamp for f in frames]))
    result = OptimizationResult(
        poses=np.stack([f.ground_truth for f in frames]),
        loop_weights=np.array([1.0, 0.05, 0.97]),
        loop_accepted=np.array([True, False, True]),
        loop_residuals=np.array([0.1, 9.0, 0.2]),
        iterations=4,
        initial_error=10.0,
        final_error=1.0,
        seconds=0.01,
        robust="gnc",
    )
    recorder.on_optimized(graph, result)
    recorder.on_topology(_topology())
    recorder.on_finished({"trajectory": str(path) + ".txt"})


@pytest.fixture(scope="module")
def rrd(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rec")
    path = folder / "run.rrd"
    _run(path, recording_id="test-run")
    return path


def test_recording_is_renamed_into_place_without_leftovers(rrd):
    assert rrd.is_file() and rrd.stat().st_size > 0
    assert [p.name for p in rrd.parent.iterdir()] == ["run.rrd"]


def test_every_entity_path_is_present_with_expected_row_counts(rrd):
    read = recording.read_recording_summary(rrd)
    scans = {recording_layout.MATCH_SCAN_QUERY, recording_layout.MATCH_SCAN_MATCHED}
    assert read["entities"] == set(recording_layout.ENTITY_PATHS) - scans
    summary = read["counts"]
    assert summary[recording_layout.PANORAMA] == N_FRAMES
    assert summary[recording_layout.ODOMETRY] == N_FRAMES
    assert summary[recording_layout.ROBOT] == N_FRAMES
    assert summary[recording_layout.LOOP_SCORE] == N_FRAMES - 10
    assert summary[recording_layout.ACCEPTED_COUNT] == N_FRAMES - 10
    assert summary[recording_layout.CANDIDATES] == N_FRAMES - 10
    # one row per frame (or the first and last detection), plus the static series style
    assert summary[recording_layout.ERROR_ODOMETRY] == N_FRAMES + 1
    assert summary[recording_layout.ERROR_OPTIMIZED] == N_FRAMES + 1
    assert summary[recording_layout.SCORE_THRESHOLD] == 2 + 1
    # the two accepted loops (15-1 and 19-8); this fake run has images, no scans
    assert summary[recording_layout.MATCH_QUERY] == summary[recording_layout.MATCH_MATCHED] == 2
    logged_once = set(recording_layout.ENTITY_PATHS) - {
        recording_layout.PANORAMA, recording_layout.ODOMETRY, recording_layout.ROBOT,
        recording_layout.LOOP_SCORE, recording_layout.ACCEPTED_COUNT, recording_layout.CANDIDATES,
        recording_layout.ERROR_ODOMETRY, recording_layout.ERROR_OPTIMIZED, recording_layout.SCORE_THRESHOLD,
        recording_layout.MATCH_QUERY, recording_layout.MATCH_MATCHED,
        recording_layout.MATCH_SCAN_QUERY, recording_layout.MATCH_SCAN_MATCHED,
    }
    for once in sorted(logged_once):
        assert summary[once] == 1, once


def test_strip_and_instance_counts(rrd):
    def instances(entity, component=STRIPS):
        return recording.read_recording_instances(rrd, entity, component)

    assert instances(recording_layout.LOOPS_ACCEPTED) == [2]
    assert instances(recording_layout.LOOPS_REJECTED) == [1]
    assert instances(recording_layout.TOPOLOGY_EDGES) == [4]
    assert instances(recording_layout.TOPOLOGY_PLACES, "Points2D:positions") == [4]
    assert instances(recording_layout.TOPOLOGY, "GraphNodes:node_ids") == [4]
    assert instances(recording_layout.TOPOLOGY, "GraphEdges:edges") == [3]  # the loop link has its own
    accepted_at = {15, 18, 19}  # 17's loop at the frame that decided it
    assert instances(recording_layout.CANDIDATES) == [int(k in accepted_at) for k in range(10, N_FRAMES)]
    assert instances(recording_layout.ODOMETRY) == [1] * N_FRAMES
    assert instances(recording_layout.PANORAMA, "EncodedImage:blob") == [1] * N_FRAMES


def test_blueprint_is_stored_with_the_recording(rrd):
    stores = recording.read_recording_stores(rrd)
    assert ("recording", "loopgraph") in stores
    assert ("blueprint", "loopgraph") in stores


def test_image_every_thins_the_images(tmp_path):
    path = tmp_path / "thin.rrd"
    _run(path, image_every=3, application_id="thin")
    counts = recording.read_recording_summary(path)["counts"]
    assert counts[recording_layout.PANORAMA] == len(range(0, N_FRAMES, 3))


def test_missing_folder_is_reported_before_any_work(tmp_path):
    with pytest.raises(DataError, match="does not exist"):
        recording.RerunRecorder(tmp_path / "absent" / "run.rrd")
    with pytest.raises(DataError, match="folder"):
        recording.RerunRecorder(tmp_path)
    with pytest.raises(ValueError, match="image_every"):
        recording.RerunRecorder(tmp_path / "run.rrd", image_every=0)
    assert list(tmp_path.iterdir()) == []


def test_context_manager_discards_the_recording_of_a_failed_run(tmp_path):
    path = tmp_path / "failed.rrd"
    frame = _frames()[0]
    with pytest.raises(RuntimeError, match="boom"), recording.RerunRecorder(path) as recorder:
        recorder.on_frame(frame, frame.odometry)
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(RuntimeError, match="finished"):
        recorder.on_frame(frame, frame.odometry)


def test_mismatched_result_is_rejected(tmp_path):
    frames = _frames()
    odometry = np.stack([f.odometry for f in frames])
    graph = build_pose_graph(odometry, np.array([0.1, 0.1, 0.01]), [_hypothesis(frames, 15, 1, 0.9)])
    result = SimpleNamespace(poses=odometry, loop_weights=np.ones(2), loop_accepted=np.ones(2, bool))
    with recording.RerunRecorder(tmp_path / "r.rrd") as recorder, pytest.raises(ValueError, match="1 loop"):
        recorder.on_optimized(graph, result)


def test_reading_a_bad_file_is_a_data_error(tmp_path):
    bad = tmp_path / "bad.rrd"
    bad.write_bytes(b"not a recording at all")
    with pytest.raises(DataError, match="cannot read"):
        recording.read_recording_summary(bad)
    with pytest.raises(DataError, match="not found"):
        recording.read_recording_summary(tmp_path / "missing.rrd")


def _run_python(script: str) -> None:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    subprocess.run([sys.executable, "-c", script], check=True, timeout=30, cwd=REPO, env=env)


def test_a_dropped_or_abandoned_recorder_leaves_no_file(tmp_path):
    frame = _frames()[0]
    recorder = recording.RerunRecorder(tmp_path / "dropped.rrd")
    recorder.on_frame(frame, frame.odometry)
    del recorder
    gc.collect()
    assert list(tmp_path.iterdir()) == []
    script = (
        "from loopgraph.eval import recording\n"
        f"rec = recording.RerunRecorder({str(tmp_path / 'exit.rrd')!r})\n"
        "rec.on_finished  # the process ends without calling it\n"
    )
    _run_python(script)
    assert list(tmp_path.iterdir()) == []


def test_only_the_recorder_imports_rerun():
    script = (
        "import sys\n"
        "from loopgraph.eval import metrics, recording_layout, trajectory_io\n"
        "assert 'rerun' not in sys.modules, 'rerun imported'\n"
        "from loopgraph.eval import recording\n"
        "assert 'rerun' in sys.modules\n"
    )
    _run_python(script)


def test_frame_without_odometry_logs_only_its_image(tmp_path):
    path = tmp_path / "images.rrd"
    with recording.RerunRecorder(path) as recorder:
        recorder.on_frame(Frame(0, 0.0, image=np.zeros((4, 8), np.uint8), camera="pinhole"), None)
    assert recording.read_recording_summary(path)["counts"] == {recording_layout.PANORAMA: 1}


def test_ground_truth_is_drawn_from_the_first_odometry_pose(tmp_path):
    from loopgraph.frontend.geometry import se2
    from loopgraph.frontend.types import Frame

    offset = se2(10.0, -4.0, 0.7)  # world frame of the reference vs the odometry frame
    recorder = recording.RerunRecorder(tmp_path / "r.rrd")
    odometry = [se2(0.5 * k, 0.1 * k, 0.05 * k) for k in range(5)]
    for k, pose in enumerate(odometry):
        frame = Frame(index=k, stamp=float(k), odometry=pose, ground_truth=offset @ pose)
        recorder.on_frame(frame, pose)
    drawn = recorder._ground_truth_in_odometry()
    np.testing.assert_allclose(drawn, np.array([p[:2, 2] for p in odometry]), atol=1e-12)
    recorder.abort()


def test_distributions_are_recorded_as_bar_charts_per_detection(tmp_path):
    path = tmp_path / "posterior.rrd"
    nodes = np.array([0.1, 0.7, 0.2])
    with recording.RerunRecorder(path) as recorder:
        for k in range(3):
            recorder.on_detection(LoopDetection(k, distributions={"nodes": nodes} if k else {}))
    counts = recording.read_recording_summary(path)["counts"]
    assert counts[f"{recording_layout.POSTERIORS}/nodes"] == 2
    # one tensor (the whole vector) per row
    entity = f"{recording_layout.POSTERIORS}/nodes"
    assert recording.read_recording_instances(path, entity, "BarChart:values") == [1, 1]


def test_a_diagnostics_series_keeps_the_plot_it_was_first_given(tmp_path):
    """Scores and counts get a plot each; a score that later leaves [0, 1] does not move."""
    path = tmp_path / "diagnostics.rrd"
    stream = rr.RecordingStream("diagnostics")
    stream.save(path, default_blueprint=recording.default_blueprint())
    kinds: dict[str, str] = {}
    first = [LoopDetection(k, diagnostics={"mass": 0.1 * k, "words": 300.0 + k}) for k in range(3)]
    later = [LoopDetection(k, diagnostics={"mass": 1.5}) for k in range(3, 5)]
    recording.log_detections(stream, first, [0, 0, 0], diagnostic_kinds=kinds)
    recording.log_detections(stream, later, [0, 0], diagnostic_kinds=kinds)
    stream.flush()
    stream.disconnect()
    counts = recording.read_recording_summary(path)["counts"]
    assert counts[f"{recording_layout.DIAGNOSTIC_SCORES}/mass"] == 5
    assert counts[f"{recording_layout.DIAGNOSTIC_MAGNITUDES}/words"] == 3
    assert f"{recording_layout.DIAGNOSTIC_MAGNITUDES}/mass" not in counts
    origins = {str(v.origin) for v in _views(recording.default_blueprint())}
    assert {recording_layout.DIAGNOSTIC_SCORES, recording_layout.DIAGNOSTIC_MAGNITUDES} <= origins


def test_a_distribution_must_be_a_vector():
    with pytest.raises(ValueError, match="1-D"):
        LoopDetection(0, distributions={"nodes": np.eye(2)})


# -- the views of issue 13 ------------------------------------------------------------------------


def _values(path, entity, component):
    return recording.read_recording_values(path, entity, component)


def test_odometry_is_sent_one_segment_per_frame(rrd):
    """O(N) data: each row holds the segment from the previous position, not the whole path."""
    rows = _values(rrd, recording_layout.ODOMETRY, STRIPS)
    assert [len(strip) for row in rows for strip in row] == [2] * N_FRAMES
    odometry = np.stack([f.odometry[:2, 2] for f in _frames()])
    ends = np.array([row[0][1] for row in rows])
    starts = np.array([row[0][0] for row in rows])
    np.testing.assert_allclose(ends, odometry, atol=1e-5)
    np.testing.assert_allclose(starts[1:], odometry[:-1], atol=1e-5)
    np.testing.assert_allclose(starts[0], odometry[0], atol=1e-5)


def test_scores_counts_and_threshold_are_separate_plots(rrd):
    scores = [v for row in _values(rrd, recording_layout.LOOP_SCORE, "Scalars:scalars") for v in row]
    counts = [v for row in _values(rrd, recording_layout.ACCEPTED_COUNT, "Scalars:scalars") for v in row]
    threshold = _values(rrd, recording_layout.SCORE_THRESHOLD, "Scalars:scalars")
    assert all(0.0 <= v <= 1.0 for v in scores)
    assert counts[-1] == 3 and counts == sorted(counts)
    assert [v for row in threshold for v in row] == [THRESHOLD, THRESHOLD]
    origins = {}
    for view in _views(recording.default_blueprint()):
        origins[str(view.origin)] = view
    assert {recording_layout.SCORES, recording_layout.COUNTS, recording_layout.ERRORS} <= set(origins)
    assert recording_layout.LOOP_SCORE.startswith(recording_layout.SCORES + "/")
    assert recording_layout.SCORE_THRESHOLD.startswith(recording_layout.SCORES + "/")
    assert recording_layout.ACCEPTED_COUNT.startswith(recording_layout.COUNTS + "/")


def _views(node):
    """Every view of a blueprint (containers walked depth first)."""
    children = getattr(node, "root_container", None) or node
    if hasattr(children, "contents") and not hasattr(children, "class_identifier"):
        for child in children.contents:
            yield from _views(child)
    elif hasattr(children, "class_identifier"):
        yield children


def test_map_hides_raw_candidates_and_accumulates_the_odometry():
    (world,) = [v for v in _views(recording.default_blueprint()) if str(v.origin) == recording_layout.WORLD]
    overrides = {str(k): v for k, v in world.visualizer_overrides.items()}
    hidden = overrides[recording_layout.CANDIDATES]
    assert hidden.visible is not None and not hidden.visible.as_arrow_array().to_pylist()[0]
    assert recording_layout.ODOMETRY in overrides
    # the loops the back end kept and rejected are shown by default
    assert not {recording_layout.LOOPS_ACCEPTED, recording_layout.LOOPS_REJECTED} & set(overrides)


def test_topology_nodes_sit_at_their_optimised_positions_with_member_counts(rrd):
    (positions,) = _values(rrd, recording_layout.TOPOLOGY, "GraphNodes:positions")
    expected = [(0.0, 0.0), (3.0, 0.0), (3.0, 3.0), (0.0, 3.0)]
    scale = recording_layout.GRAPH_SCALE
    np.testing.assert_allclose(positions, [(scale * x, -scale * y) for x, y in expected])
    (labels,) = _values(rrd, recording_layout.TOPOLOGY, "GraphNodes:labels")
    assert labels == ["0: 2", "1: 2 (1)", "2: 2", "3: 2 (1)"]  # member frames (loops closed inside)
    # the loop edge 3-0 is drawn apart (directed, own entity); the three traversals stay
    (traversals,) = _values(rrd, recording_layout.TOPOLOGY, "GraphEdges:edges")
    (links,) = _values(rrd, recording_layout.TOPOLOGY_LOOP_LINKS, "GraphEdges:edges")
    assert len(traversals) == 3 and len(links) == 1
    assert {links[0]["first"], links[0]["second"]} == {"0", "3"}
    (kind,) = _values(rrd, recording_layout.TOPOLOGY_LOOP_LINKS, "GraphEdges:graph_type")
    assert kind == [2]  # GraphType.Directed


def test_loop_images_are_the_query_and_matched_frames_at_the_query(rrd):
    frames = _frames()
    queries = _values(rrd, recording_layout.MATCH_QUERY, "EncodedImage:blob")
    matched = _values(rrd, recording_layout.MATCH_MATCHED, "EncodedImage:blob")
    assert len(queries) == len(matched) == 2
    pairs = [(15, 1), (19, 8)]
    for (q, m), q_blob, m_blob in zip(pairs, queries, matched, strict=True):
        # the fake frames are narrower than a thumbnail: kept as they are
        assert bytes(q_blob[0]) == recording.encode_image(frames[q].image)
        assert bytes(m_blob[0]) == recording.encode_image(frames[m].image)


def test_thumbnails_shrink_wide_images_only():
    colour = np.zeros((128, 512, 3), np.uint8)
    colour[..., 0] = 200  # red in RGB: must stay red (not become blue) through cv2's BGR
    for image in (colour, recording.encode_image(colour)):
        small = cv2.imdecode(np.frombuffer(recording.thumbnail(image), np.uint8), cv2.IMREAD_UNCHANGED)
        assert small.shape == (64, 256, 3)
        assert small[..., 2].mean() > 150 and small[..., 0].mean() < 50  # BGR: red high, blue low
    narrow = recording.encode_image(np.full((10, 20), 7, np.uint8))
    assert recording.thumbnail(narrow) == narrow


def _drifting_frames(scans: bool) -> list[Frame]:
    """Frames whose odometry drifts in heading, with scans of a square room instead of images."""
    from loopgraph.frontend.types import LaserScan

    angle = np.linspace(0.0, 2.0 * np.pi, N_FRAMES, endpoint=False)
    truth = se2(5 * np.cos(angle), 5 * np.sin(angle), angle + np.pi / 2)
    drift = np.cumsum(np.full(N_FRAMES, 0.01))
    odometry = se2(5 * np.cos(angle + drift), 5 * np.sin(angle + drift), angle + drift + np.pi / 2)
    beams = np.linspace(-np.pi, np.pi, 90, endpoint=False)
    scan = LaserScan(ranges=2.0 + 0.5 * np.cos(4 * beams), angles=beams, max_range=10.0) if scans else None
    return [
        Frame(index=k, stamp=0.5 * k, scan=scan, odometry=odometry[k], ground_truth=truth[k])
        for k in range(N_FRAMES)
    ]


def test_position_errors_are_the_ate_of_metrics_json(tmp_path):
    from loopgraph.eval.metrics import ate
    from loopgraph.eval.trajectory_io import trajectory_from_se2

    frames = _drifting_frames(scans=False)
    stamps = np.array([f.stamp for f in frames])
    truth = np.stack([f.ground_truth for f in frames])
    odometry = np.stack([f.odometry for f in frames])
    optimized = truth @ se2(0.0, 0.05, 0.0)  # a smaller circle: no rigid motion removes it
    path = tmp_path / "errors.rrd"
    stream = rr.RecordingStream("errors-test")
    stream.save(path)
    errors = recording.log_position_errors(stream, np.arange(N_FRAMES), stamps, truth, odometry, optimized)
    stream.flush()
    stream.disconnect()
    reference = trajectory_from_se2(stamps, truth)
    for name, poses in (("odometry", odometry), ("optimized", optimized)):
        expected = ate(trajectory_from_se2(stamps, poses), reference, align="se2").rmse
        assert np.sqrt(np.mean(errors[name] ** 2)) == pytest.approx(expected, rel=1e-9)
    assert errors["odometry"].max() > 0.1  # the drift shows
    np.testing.assert_allclose(errors["optimized"], 0.05, atol=1e-9)
    logged = _values(path, recording_layout.ERROR_ODOMETRY, "Scalars:scalars")
    np.testing.assert_allclose([row[0] for row in logged], errors["odometry"])


def test_laser_loops_overlay_the_two_scans_in_the_query_frame(tmp_path):
    path = tmp_path / "laser.rrd"
    frames = _drifting_frames(scans=True)
    _run(path, frames=frames)
    counts = recording.read_recording_summary(path)["counts"]
    assert counts[recording_layout.MATCH_SCAN_QUERY] == counts[recording_layout.MATCH_SCAN_MATCHED] == 2
    assert recording_layout.MATCH_QUERY not in counts and recording_layout.PANORAMA not in counts
    query = _values(path, recording_layout.MATCH_SCAN_QUERY, "Points2D:positions")
    matched = _values(path, recording_layout.MATCH_SCAN_MATCHED, "Points2D:positions")
    # every frame sees the same room and the loop measurement is the odometry's relative pose
    # (``_hypothesis``): the matched scan moved into the query frame lands where the odometry puts it
    for (q, m), q_row, m_row in zip([(15, 1), (19, 8)], query, matched, strict=True):
        T = relative(frames[q].odometry, frames[m].odometry)  # match in the query frame
        points = frames[m].scan.points()
        np.testing.assert_allclose(m_row, points @ T[:2, :2].T + T[:2, 2], atol=1e-4)
        np.testing.assert_allclose(q_row, frames[q].scan.points(), atol=1e-5)


def test_one_result_can_be_logged_without_the_pipeline(tmp_path):
    """The notebook use: a stream of one's own, one log_* call, no recorder."""
    path = tmp_path / "one.rrd"
    stream = rr.RecordingStream("notebook")
    stream.save(path, default_blueprint=recording.default_blueprint())
    recording.log_topology(stream, _topology(), frame=3)
    stream.flush()
    stream.disconnect()
    counts = recording.read_recording_summary(path)["counts"]
    assert counts[recording_layout.TOPOLOGY] == 1 and counts[recording_layout.TOPOLOGY_EDGES] == 1


def test_threshold_is_read_from_the_method_configuration():
    from loopgraph.frontend.laser.config import LaserBayesConfig
    from loopgraph.frontend.methods.fourier_signature import FourierSignatureConfig

    assert recording_layout.threshold_of(FourierSignatureConfig()) == FourierSignatureConfig().min_score
    assert recording_layout.threshold_of(LaserBayesConfig()) == LaserBayesConfig().min_posterior
    assert recording_layout.threshold_of({"min_score": 0.3}) == 0.3
    assert recording_layout.threshold_of({"other": 1.0}) is None
