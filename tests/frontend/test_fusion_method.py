"""Methods ``appearance`` and ``fusion``: registry, spelling, config, a scripted run through the pipeline."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from loopgraph.backend.pipeline import run_pipeline
from loopgraph.eval.config_io import dumps_toml
from loopgraph.eval.outputs import evidence_columns
from loopgraph.eval.run_config import dumps_run_config, load_run_config, run_config_from_mapping
from loopgraph.frontend.config import ConfigError
from loopgraph.frontend.evidence.fusion import FUSION_KEYS
from loopgraph.frontend.geometry import se2
from loopgraph.frontend.methods import default_method, make_method
from loopgraph.frontend.methods.fusion import AppearanceMethod, FusionConfig, FusionMethod
from loopgraph.frontend.types import Frame, LoopDetection, LoopHypothesis, Sequence


def test_appearance_is_the_default_on_images_and_plus_spells_a_fusion(tmp_path: Path) -> None:
    assert default_method(("image", "scan", "odometry")) == "appearance"
    appearance = make_method("appearance")
    assert isinstance(appearance, AppearanceMethod) and list(appearance.members) == ["sphere-tsidf"]
    fused = make_method("appearance+laser-bayes")
    assert isinstance(fused, FusionMethod) and list(fused.members) == ["sphere-tsidf", "laser-bayes"]
    config = run_config_from_mapping({"method": {"name": "appearance+fs", "tolerance": 6}})
    assert config.method.name == "fusion"
    assert config.method.options == FusionConfig(methods=("appearance", "fs"), tolerance=6)
    path = tmp_path / "config.toml"
    path.write_text(dumps_run_config(config))
    assert load_run_config(path) == config


@pytest.mark.parametrize(
    "name, message",
    [
        ("appearance+", "empty name"),
        ("fusion+fs", "other than fusion, got 'fusion'"),
        ("appearance+sphere-tsidf", "lists a method twice"),
        ("fs+nope", "got 'nope'"),
    ],
)
def test_bad_member_lists_are_errors_naming_them(name: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        run_config_from_mapping({"method": {"name": name}})


class _Scripted:
    """A member that proposes (and accepts) fixed hypotheses at their query frames."""

    config = None

    def __init__(self, name: str, hypotheses: list[LoopHypothesis]) -> None:
        self.name = name
        self._by_query = {h.query: h for h in hypotheses}

    def observe(self, frame: Frame) -> LoopDetection:
        h = self._by_query.get(frame.index)
        return LoopDetection(frame.index, (h,) if h else (), (h,) if h else ())

    def finish(self) -> list[LoopHypothesis]:
        return list(self._by_query.values())

    def reset(self) -> None:
        pass


def _circle(n: int = 130, period: int = 100) -> Sequence:
    """Frames driving a circle of ``period`` frames; odometry equals the truth."""
    poses = [se2(10 * np.cos(2 * np.pi * k / period), 10 * np.sin(2 * np.pi * k / period),
                 2 * np.pi * k / period + np.pi / 2) for k in range(n)]  # fmt: skip
    return Sequence("circle", [Frame(k, 0.5 * k, odometry=p, ground_truth=p) for k, p in enumerate(poses)],
                    ("odometry", "ground_truth"))  # fmt: skip


def _loop(query: int, match: int, method: str) -> LoopHypothesis:
    return LoopHypothesis(query, match, 0.9, method, {}, se2(0.0, 0.0, 0.0), np.diag([11.0, 11.0, 400.0]))


def _calibration(path: Path, belief: float, ignorance: float) -> Path:
    """A calibration file in which every score of fs, laser-bayes and sphere-tsidf maps to ``belief``."""
    knots = {"scores": [0.0, 1.0], "beliefs": [belief, belief]}
    variant = {"ignorance": ignorance, "accepted": knots, "candidate": knots}
    members = ("fs", "laser-bayes", "sphere-tsidf")
    path.write_text(dumps_toml({m: {"odometry": variant, "images": variant} for m in members}))
    return path


def _run(members: dict[str, list[LoopHypothesis]], calibration: Path, **options):
    config = FusionConfig(methods=tuple(members), calibration=str(calibration), d_th=4.0, **options)
    method = FusionMethod(config)
    method.members = {name: _Scripted(name, hyps) for name, hyps in members.items()}
    method.reset()
    return method, run_pipeline(_circle(), method)


def test_two_sources_agreeing_pass_where_one_alone_does_not(tmp_path: Path) -> None:
    calibration = _calibration(tmp_path / "cal.toml", belief=0.8, ignorance=0.5)
    revisit_fs = [_loop(100 + 3 * k, 3 * k, "fs") for k in range(8)]  # one lap later, sparse: no neighbours
    revisit_laser = [_loop(101 + 3 * k, 1 + 3 * k, "laser-bayes") for k in range(8)]  # d_H 2 from fs's
    wrong = [_loop(60, 5, "laser-bayes")]  # 19 m away by odometry
    alone, run_alone = _run({"fs": revisit_fs}, calibration)
    assert run_alone.hypotheses == []  # 0.8 x 0.5 = 0.4 support each: below 0.9
    both, run = _run({"fs": revisit_fs, "laser-bayes": revisit_laser + wrong}, calibration)
    # fs (100, 0) with laser (101, 1): Dempster of two (0.4, 0.1, 0.5) masses -> support 0.6 / 0.96
    supports = sorted(f.hypothesis.score for f in both.fused)
    assert supports[0] < 1e-3  # the wrong one: odometry
    assert supports[-1] == pytest.approx((0.4 * 0.4 + 2 * 0.4 * 0.5) / (1 - 2 * 0.4 * 0.1))
    assert all(f.conflict == pytest.approx(0.08) for f in both.fused if len(f.members) == 2)
    assert run.hypotheses == []  # 0.625 < 0.9: two moderately sure sources are not enough here
    sure = _calibration(tmp_path / "sure.toml", belief=0.98, ignorance=0.1)
    _, run = _run({"fs": revisit_fs, "laser-bayes": revisit_laser + wrong}, sure)
    assert [(h.query, h.match) for h in run.hypotheses] == [(h.query, h.match) for h in revisit_fs]
    assert set(FUSION_KEYS) <= set(run.hypotheses[0].evidence)
    assert set(FUSION_KEYS) <= set(evidence_columns(run))


def test_member_loops_hand_over_each_sure_members_own_frame_pair_too(tmp_path: Path) -> None:
    revisit_fs = [_loop(100 + 3 * k, 3 * k, "fs") for k in range(8)]
    revisit_laser = [_loop(101 + 3 * k, 1 + 3 * k, "laser-bayes") for k in range(8)]
    members = {"fs": revisit_fs, "laser-bayes": revisit_laser}
    pairs = {
        "fs": {(h.query, h.match) for h in revisit_fs},
        "laser-bayes": {(h.query, h.match) for h in revisit_laser},
    }
    # each alone sure (support 0.99 x 0.95 >= 0.9): both of a group's pairs; else its representative
    for belief, ignorance, handed in (
        (0.99, 0.05, pairs["fs"] | pairs["laser-bayes"]),
        (0.98, 0.1, pairs["fs"]),
    ):
        calibration = _calibration(tmp_path / f"cal{belief}.toml", belief=belief, ignorance=ignorance)
        _, representatives = _run(members, calibration)
        _, both = _run(members, calibration, member_loops=True)
        assert {(h.query, h.match) for h in representatives.hypotheses} == pairs["fs"]
        assert {(h.query, h.match) for h in both.hypotheses} == handed


def test_command_line_takes_the_plus_spelling(tmp_path: Path, capsys) -> None:
    from loopgraph.eval.cli import main
    from loopgraph.eval.run_config import RunConfig, with_overrides

    config = with_overrides(RunConfig(), method="appearance+laser-bayes")
    assert config.method.name == "fusion" and config.method.options.methods == ("appearance", "laser-bayes")
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as exit_:
        main(["process", "synthetic", "--method", "appearance+nope", "--out", str(out), "--no-progress"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "argument --method: unknown method 'nope'" in err[-1] and not out.exists()


class _PanoramaOnly(_Scripted):
    """A scripted member whose model needs 360-degree panoramas, counting the frames it saw."""

    cameras = ("equirectangular",)

    def __init__(self, name: str, hypotheses: list[LoopHypothesis]) -> None:
        super().__init__(name, hypotheses)
        self.seen = 0

    def observe(self, frame: Frame) -> LoopDetection:
        self.seen += 1
        return super().observe(frame)


def test_a_member_is_not_asked_about_frames_its_model_does_not_hold_for(tmp_path: Path, caplog) -> None:
    calibration = _calibration(tmp_path / "sure.toml", belief=0.98, ignorance=0.1)
    revisit = [_loop(100 + k, k, "fs") for k in range(8)]  # neighbours of each other (d_H 2)
    sequence = _circle()

    def run(camera: str):
        image = np.zeros((2, 4), np.uint8)
        frames = [dataclasses.replace(f, image=image, camera=camera) for f in sequence.frames]
        method = FusionMethod(FusionConfig(methods=("fs",), calibration=str(calibration), d_th=4.0))
        method.members = {"fs": _PanoramaOnly("fs", revisit)}
        method.reset()
        return method, run_pipeline(Sequence("circle", frames, (*sequence.sensors, "image")), method)

    panoramas, on_panoramas = run("equirectangular")
    assert panoramas.members["fs"].seen == len(sequence.frames) and len(on_panoramas.hypotheses) == 8
    with caplog.at_level("WARNING"):
        pinhole, on_pinhole = run("pinhole")
    assert pinhole.members["fs"].seen == 0 and on_pinhole.hypotheses == []
    warnings = [r.getMessage() for r in caplog.records if "does not model" in r.getMessage()]
    assert warnings == ["fusion: member fs does not model pinhole frames (from frame 0): no evidence from it"]


def test_the_exclusion_window_is_that_of_the_members_that_run(tmp_path: Path) -> None:
    calibration = _calibration(tmp_path / "sure.toml", belief=0.98, ignorance=0.1)
    config = FusionConfig(methods=("appearance", "fs"), calibration=str(calibration), d_th=4.0)
    windows = config.member_windows
    age = windows["sphere-tsidf"] + 2  # older than sphere-tsidf's window, younger than fs's
    assert age <= windows["fs"] and config.exclusion_window == windows["fs"]
    sequence = _circle()

    def candidates(camera: str) -> list[tuple[int, int]]:
        method = FusionMethod(config)
        method.members = {
            "sphere-tsidf": _Scripted("sphere-tsidf", [_loop(100, 100 - age, "sphere-tsidf")]),
            "fs": _PanoramaOnly("fs", []),
        }
        method.reset()
        image = np.zeros((2, 4), np.uint8)
        found = []
        for f in sequence.frames:
            detection = method.observe(dataclasses.replace(f, image=image, camera=camera))
            found += [(h.query, h.match) for h in detection.candidates]
        return found

    assert candidates("equirectangular") == []  # fs runs: its wider window holds for both
    assert candidates("pinhole") == [(100, 100 - age)]  # fs does not run: sphere-tsidf's own window
