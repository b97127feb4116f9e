"""Outlier rejection as its own stage before the solver, testable without gtsam."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from loopgraph.backend.config import BackendConfig
from loopgraph.backend.rejection import KeepAll, PairwiseConsistency, make_rejection
from tests.backend.test_robust import scenario


def test_rejection_modules_load_without_gtsam() -> None:
    code = (
        "import sys\n"
        "import loopgraph.backend.rejection, loopgraph.backend.config, loopgraph.backend.pcm\n"
        "import loopgraph.backend.solve\n"
        "print('gtsam' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.mark.parametrize("dim", [2, 3])
def test_pcm_stage_keeps_exactly_the_correct_loops(dim: int) -> None:
    s = scenario(dim=dim)
    keep = make_rejection("pcm").reject(s.graph)
    assert keep.dtype == bool and keep.shape == (len(s.graph.loops),)
    np.testing.assert_array_equal(keep, ~s.is_outlier)
    assert KeepAll().reject(s.graph).all()


def test_pcm_probability_is_checked() -> None:
    with pytest.raises(ValueError, match="probability"):
        PairwiseConsistency(1.5)
    with pytest.raises(ValueError, match="unknown outlier rejection"):
        make_rejection("ransac")


def test_the_pcm_spelling_is_the_stage_plus_the_solver() -> None:
    config = BackendConfig(robust="pcm+cauchy")
    assert (config.rejection, config.robust, config.label) == ("pcm", "cauchy", "pcm+cauchy")
    assert BackendConfig(robust="cauchy", rejection="pcm") == config
    with pytest.raises(ValueError, match="needs incremental = false"):
        BackendConfig(robust="cauchy", rejection="pcm", incremental=True)


def test_solve_uses_the_stage_and_a_given_decision() -> None:
    from loopgraph.backend.solve import solve, solve_robust

    s = scenario()
    result = solve(s.graph, BackendConfig(robust="none", rejection="pcm"))
    np.testing.assert_array_equal(result.loop_accepted, ~s.is_outlier)
    assert np.all(result.loop_weights[s.is_outlier] == 0.0)
    assert result.robust == "pcm+none"
    # a decision made once (a benchmark) is used as is: keeping everything lets the wrong loops in
    given = solve_robust(s.graph, "pcm+none", keep=np.ones(len(s.is_outlier), dtype=bool))
    assert given.loop_accepted.all()
