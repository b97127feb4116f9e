"""``process`` with the MCL back end: the run's metrics show the map corrected at its loop closures."""

import tomllib

import loopgraph


def test_process_with_mcl_reduces_the_shape_difference(tmp_path):
    config = {"method": {"name": "appearance-map"}, "backend": {"solver": "mcl", "particles": 100}}
    result = loopgraph.process(
        "synthetic", dataset_options={"frames": 250}, config=config, out=tmp_path / "run"
    )
    metrics = result.metrics
    assert metrics["robust"] == "mcl" and metrics["loops_accepted"] > 0
    assert metrics["mu_optimized"] < metrics["mu_odometry"] / 5  # measured: 0.00056 against 0.0047
    assert metrics["ate_rmse_optimized"] < metrics["ate_rmse_odometry"]
    written = tomllib.loads((tmp_path / "run" / "config.toml").read_text())
    assert written["backend"]["solver"] == "mcl" and written["backend"]["particles"] == 100
