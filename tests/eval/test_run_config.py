"""The typed run configuration: TOML in, TOML out, unknown keys named, overrides."""

from __future__ import annotations

from pathlib import Path

import pytest

from loopgraph.backend.config import BackendConfig
from loopgraph.eval.run_config import (
    RunConfig,
    dumps_run_config,
    load_run_config,
    run_config_from_mapping,
    with_overrides,
)
from loopgraph.frontend.config import ConfigError
from loopgraph.frontend.datasets import dataset_config
from loopgraph.frontend.errors import DataError


def _roundtrip(config: RunConfig, tmp_path: Path) -> RunConfig:
    path = tmp_path / "config.toml"
    path.write_text(dumps_run_config(config))
    return load_run_config(path)


def test_default_config_round_trips(tmp_path: Path) -> None:
    config = RunConfig()
    again = _roundtrip(config, tmp_path)
    assert again == config
    assert dumps_run_config(again) == dumps_run_config(config)


def test_every_table_round_trips_with_non_defaults(tmp_path: Path) -> None:
    config = run_config_from_mapping(
        {
            "dataset": {"source": "synthetic", "seed": 7, "frames": 120, "illumination_change": 0.2},
            "method": {"name": "laser-bayes", "dimension": 30, "icp_start_degrees": [0.0, 15.0]},
            "backend": {"robust": "pcm+dcs", "dcs_phi": 2.5, "pcm_probability": 0.95, "kernel_k": 3.0},
            "outputs": {"loop_tolerance": 2, "recording": True},
        }
    )
    assert config.backend.robust == "dcs" and config.backend.rejection == "pcm"
    assert config.backend.label == "pcm+dcs"
    assert config.method.options.icp_start_degrees == (0.0, 15.0)
    assert config.seed == 7
    assert _roundtrip(config, tmp_path) == config


def test_carmen_options_are_a_dataclass_with_a_noise_table(tmp_path: Path) -> None:
    config = run_config_from_mapping(
        {"dataset": {"source": "x/intel.log.gz", "odometry": "reference+noise", "noise": {"alpha1": 0.01}}}
    )
    assert config.dataset.kind == "carmen"
    assert Path(config.dataset.source).is_absolute()
    assert config.dataset.options.noise.alpha1 == 0.01
    text = dumps_run_config(config)
    assert "[dataset.noise]" in text
    assert _roundtrip(config, tmp_path) == config


@pytest.mark.parametrize(
    ("tables", "named"),
    [
        ({"backend": {"robustness": "gnc"}}, "backend.robustness"),
        ({"method": {"name": "fs", "componentz": 3}}, "method.componentz"),
        ({"dataset": {"frame": 3}}, "dataset.frame"),
        ({"dataset": {"source": "a/b.log", "frames": 3}}, "dataset.frames"),
        ({"dataset": {"noise": {"alpha9": 1.0}, "source": "a.log"}}, "dataset.noise.alpha9"),
        ({"solver": {}}, "solver"),
    ],
)
def test_unknown_keys_name_the_key_and_the_allowed_ones(tables, named) -> None:
    with pytest.raises(ConfigError, match=named.replace(".", r"\.")) as info:
        run_config_from_mapping(tables)
    assert "allowed" in str(info.value)


def test_bad_file_is_one_line_naming_the_file(tmp_path: Path) -> None:
    path = tmp_path / "run.toml"
    path.write_text("[backend]\nrobust = 'gnc'\nphi = 2\n")
    with pytest.raises(DataError) as info:
        load_run_config(path)
    message = str(info.value)
    assert str(path) in message and "backend.phi" in message and "\n" not in message
    path.write_text("[backend\n")
    with pytest.raises(DataError, match="not valid TOML"):
        load_run_config(path)


def test_seed_record_and_dataset_seed_must_agree() -> None:
    assert run_config_from_mapping({"seed": 4}).seed == 4
    with pytest.raises(ConfigError, match="disagrees"):
        run_config_from_mapping({"seed": 4, "dataset": {"seed": 5}})


def test_backend_defaults_follow_the_solver_mode() -> None:
    assert BackendConfig().robust == "staged"
    assert BackendConfig(incremental=True).robust == "staged"
    with pytest.raises(ValueError, match="no incremental form"):
        BackendConfig(incremental=True, robust="gnc")
    with pytest.raises(ValueError, match="unknown robust option"):
        BackendConfig(robust="pcm+pcm+gnc")


def test_overrides_keep_options_of_the_same_kind_and_reset_others() -> None:
    base = run_config_from_mapping(
        {"dataset": {"frames": 80, "seed": 3}, "method": {"name": "fs", "min_score": 0.9}}
    )
    moved = with_overrides(base, dataset_options={"seed": 5})
    assert (moved.dataset.options.frames, moved.seed) == (80, 5)
    assert moved.method.options.min_score == 0.9
    other = with_overrides(base, method="laser-bayes", robust="pcm+cauchy")
    assert other.method.name == "laser-bayes" and other.backend.label == "pcm+cauchy"
    carmen = with_overrides(base, dataset="run.log.gz", dataset_options={"odometry": "log-increments"})
    assert carmen.dataset.kind == "carmen" and carmen.dataset.options.odometry == "log-increments"
    with pytest.raises(ConfigError, match="dataset.frames"):
        with_overrides(base, dataset="run.log.gz", dataset_options={"frames": 3})


def test_folder_takes_no_options(tmp_path: Path) -> None:
    assert dataset_config(tmp_path).options is None
    with pytest.raises(ConfigError, match="takes no options"):
        dataset_config(tmp_path, {"seed": 1})
