"""Cost of holding a heading-bias variable in the graph: ``gtsam.CustomFactor`` odometry against
``BetweenFactorPose2``, on a cached front end's odometry chain (no loops).

The alternative ``backend.heading_bias`` did not take: every odometry factor ``k -> k+1`` becomes a
``CustomFactor`` on ``(x_k, x_k+1, b)`` whose heading error is shifted by ``b`` times the
increment's translation (first order in ``b``; enough to time it: each call linearises one
``BetweenFactorPose2``, as a full implementation would), with a prior on ``b``. Timed: one
``linearize`` of the whole graph and one Levenberg--Marquardt iteration of gtsam's C++ optimiser,
each for the plain and the custom chain, in one process.

Usage::

    OMP_NUM_THREADS=1 python scripts/measure_bias_factor_cost.py CACHE/frontend/freiburg-079-s0.pkl
"""

from __future__ import annotations

import argparse
import pickle
import sys
import time
from pathlib import Path

import gtsam
import numpy as np

from loopgraph.frontend.geometry import relative, se2_params

BIAS_KEY = gtsam.symbol("b", 0)


def chain(odometry: np.ndarray, custom: bool) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
    """The odometry chain (anchored), plain or with the bias variable in every factor."""
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    graph.add(
        gtsam.PriorFactorPose2(
            0, gtsam.Pose2(*se2_params(odometry[0])), gtsam.noiseModel.Isotropic.Sigma(3, 1e-6)
        )
    )
    for k, params in enumerate(se2_params(odometry)):
        values.insert(k, gtsam.Pose2(*params))
    noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([0.01, 0.01, 0.005]))
    if custom:
        values.insert(BIAS_KEY, np.zeros(1))
        graph.add(gtsam.PriorFactorVector(BIAS_KEY, np.zeros(1), gtsam.noiseModel.Isotropic.Sigma(1, 0.01)))
    for k, (dx, dy, dtheta) in enumerate(se2_params(relative(odometry[:-1], odometry[1:]))):
        measured = gtsam.Pose2(dx, dy, dtheta)
        if not custom:
            graph.add(gtsam.BetweenFactorPose2(k, k + 1, measured, noise))
            continue
        between = gtsam.BetweenFactorPose2(k, k + 1, measured, gtsam.noiseModel.Unit.Create(3))
        t = float(np.hypot(dx, dy))

        def error(_, values, jacobians, between=between, t=t):
            e = np.array(between.unwhitenedError(values))
            e[2] += values.atVector(BIAS_KEY)[0] * t
            if jacobians is not None:
                A, _ = between.linearize(values).jacobian()
                jacobians[0], jacobians[1] = A[:, :3], A[:, 3:]
                jacobians[2] = np.array([[0.0], [0.0], [t]])
            return e

        graph.add(gtsam.CustomFactor(noise, [k, k + 1, BIAS_KEY], error))
    return graph, values


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("cell", type=Path, help="a bench_odometry_noise front-end pickle")
    args = parser.parse_args(argv)
    odometry = pickle.loads(args.cell.read_bytes())["odometry"]
    for custom in (False, True):
        graph, values = chain(odometry, custom)
        tick = time.perf_counter()
        graph.linearize(values)
        linearize = time.perf_counter() - tick
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(1)
        tick = time.perf_counter()
        gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
        iteration = time.perf_counter() - tick
        name = "CustomFactor with b" if custom else "BetweenFactorPose2"
        print(f"{name}: {len(odometry) - 1} odometry factors, linearize {linearize:.3f} s, "
              f"one LM iteration {iteration:.3f} s", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
