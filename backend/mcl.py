"""Monte-Carlo localisation with landmarks at loop closures: the metric map of Payá et al. (seed 003).

The second back end beside GTSAM (``[backend] solver = "mcl"``), on the same pose graph: its
odometry chain drives the prediction and its loop constraints (the front end's hypotheses,
exactly those GTSAM gets) are the only updates. No gtsam here.

Algorithm (the paper's section "Constructing a Metric Map"):

- *Start.* ``M`` particles ``(x, y, theta)`` drawn from a narrow Gaussian at the first node's
  pose (std 0.01 m, 0.01 m, 0.005 rad); the first landmark is that pose.
- *Prediction* at every node: each particle moves by the odometry increment of the graph's
  ``k-1 -> k`` constraint plus a draw of its noise (the constraint's covariance), composed on
  the particle's own pose.
- *Landmarks.* Every node keeps the particle set it had (``history``): a node's landmark is that
  set, its position the particles' mean. The paper adds to the map only the representatives of
  the topological nodes; keeping every node's set costs ``N M`` poses and lets any loop name its
  match node as the landmark.
- *Update and resampling, only at loop closures* (query ``q``, match ``l``), with eq. 3:
  ``w_i = exp(-v_i S^-1 v_i^T) exp(-h S_d^-1 h^T)``, ``v_i`` the difference between the
  landmark's position (moved by the loop's measured relative translation, zero for an
  appearance loop) and particle ``i``, ``S = diag(sigma^2, sigma^2)`` (``mcl_sigma``), ``h`` the
  descriptor difference of the two images and ``S_d = mcl_descriptor_sigma^2``; then systematic
  resampling with replacement.

Choices the paper leaves open, and deviations (each for a reason):

- ``mcl_landmark = "particle"`` (default) reads ``v_i`` per particle: particle ``i``'s own
  estimate of the landmark (its ancestor's pose at node ``l``), so a particle is weighed by
  whether *its* path closes the loop; resampling then also resamples the landmarks' particle
  sets (they share ancestry), which corrects every node between the two visits, not only the
  robot. ``"mean"`` is the paper's text read literally: one landmark position for all particles
  (then the nodes before a loop keep their odometry drift).
- ``h`` is not stored in a pose graph; for unit-norm descriptors it follows from the loop's
  score (its ``belief``), ``score = 1 - h^2 / 2``, so ``h = sqrt(2 (1 - belief))``. For one loop
  at a time the descriptor factor is the same for every particle: it scales the weights and
  does not change the resampling (it would matter when several landmarks compete).
- *Gate.* A loop whose landmark is farther than ``mcl_gate`` sigma from *every* particle is
  rejected (no update): with eq. 3 alone a wrong loop (a twin place across the building) would
  pull the whole set onto it. GTSAM's robust kernels play the same role.
- Output poses are the particles' mean at every node under the final ancestry (the set at the
  end traced back through every resampling), a smoothed estimate; the robot's filtered estimate
  at node ``k`` is the mean of ``history[k]``.

Seeded: ``mcl_seed`` fixes every draw, so a run is reproducible.
"""

from __future__ import annotations

import time

import numpy as np

from loopgraph.backend.config import BackendConfig
from loopgraph.backend.pose_graph import OptimizationResult, PoseGraph
from loopgraph.frontend.geometry import relative, se2, se2_params, wrap_angle

__all__ = ["MclRun", "localize", "run_mcl", "systematic_resample", "graph_error"]

_START_SIGMAS = np.array([0.01, 0.01, 0.005])  # the narrow Gaussian at the first node [m, m, rad]


def compose(poses: np.ndarray, increments: np.ndarray) -> np.ndarray:
    """``poses ⊕ increments`` for (x, y, theta) rows, shape (M, 3) each (increment in the pose's frame)."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    out = np.empty_like(poses)
    out[:, 0] = poses[:, 0] + c * increments[:, 0] - s * increments[:, 1]
    out[:, 1] = poses[:, 1] + s * increments[:, 0] + c * increments[:, 1]
    out[:, 2] = wrap_angle(poses[:, 2] + increments[:, 2])
    return out


def systematic_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices drawn with replacement in proportion to ``weights`` (systematic resampling), shape (M,).

    One uniform draw ``u`` places ``M`` evenly spaced pointers ``(u + i) / M`` on the cumulative
    weights: each particle is kept ``floor`` or ``ceil`` of ``M w_i`` times (lower variance than
    independent draws).
    """
    m = len(weights)
    cumulative = np.cumsum(weights / weights.sum())
    cumulative[-1] = 1.0
    return np.searchsorted(cumulative, (rng.random() + np.arange(m)) / m).astype(np.int64)


def _mean_pose(particles: np.ndarray) -> np.ndarray:
    """Mean (x, y) and circular mean heading of (M, 3) particles, shape (3,)."""
    theta = np.arctan2(np.sin(particles[:, 2]).mean(), np.cos(particles[:, 2]).mean())
    return np.array([particles[:, 0].mean(), particles[:, 1].mean(), theta])


class MclRun:
    """What ``run_mcl`` leaves: every node's particle set and the resampling events.

    Attributes
    ----------
    history : ndarray, shape (N, M, 3)
        Particles at each node after its updates (``x, y`` [m], ``theta`` [rad]).
    events : list of (int, ndarray)
        ``(node, indices)`` of each resampling, in order; ``indices[p]`` is the particle that
        new particle ``p`` copies.
    accepted : ndarray, shape (L,), bool
        Per loop constraint (``PoseGraph.loops`` order): whether it updated the set.
    step_seconds : ndarray, shape (N,)
        Wall time of each node's prediction and updates [s].
    """

    def __init__(self, history, events, accepted, step_seconds) -> None:
        self.history, self.events, self.accepted, self.step_seconds = history, events, accepted, step_seconds

    def ancestors(self, node: int, after: int | None = None) -> np.ndarray:
        """Index in ``history[node]`` of each particle of the set after ``after`` events, shape (M,).

        ``after`` None: after every event so far.
        """
        events = self.events if after is None else self.events[:after]
        a = np.arange(self.history.shape[1])
        for frame, indices in reversed(events):
            if frame <= node:
                break
            a = indices[a]
        return a

    def smoothed(self) -> np.ndarray:
        """Mean pose of every node under the final ancestry, shape (N, 3)."""
        n, m = self.history.shape[:2]
        out = np.empty((n, 3))
        a = np.arange(m)
        pending = list(self.events)
        for k in range(n - 1, -1, -1):
            out[k] = _mean_pose(self.history[k][a])
            while pending and pending[-1][0] == k:  # events at k map k's set back to k-1's
                a = pending.pop()[1][a]
        return out

    def filtered(self) -> np.ndarray:
        """Mean pose of every node's set when it was made, shape (N, 3)."""
        return np.stack([_mean_pose(p) for p in self.history])


def _chain(graph: PoseGraph) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per node k >= 1: the odometry increment (x, y, theta) from k-1 and its covariance's Cholesky factor."""
    steps: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for c in graph.constraints:
        if c.kind == "odometry" and c.j == c.i + 1:
            steps[c.j] = (se2_params(c.T_i_j), np.linalg.cholesky(np.linalg.inv(c.information)))
    missing = [k for k in range(1, len(graph)) if k not in steps]
    if missing:
        raise ValueError(
            f"mcl needs an odometry constraint k-1 -> k for every node; node {missing[0]} has none"
        )
    return [steps[k] for k in range(1, len(graph))]


def run_mcl(graph: PoseGraph, config: BackendConfig) -> MclRun:
    """Run the particle filter over the graph's nodes in order (see the module docstring)."""
    if graph.dim != 3:
        raise ValueError("mcl runs on planar (SE(2)) pose graphs only")
    n, m = len(graph), int(config.particles)
    rng = np.random.default_rng(config.mcl_seed)
    chain = _chain(graph)
    by_query: dict[int, list[tuple[int, int, np.ndarray, float]]] = {}
    for k, c in enumerate(graph.loops):
        landmark, query, T = (c.i, c.j, c.T_i_j) if c.i < c.j else (c.j, c.i, np.linalg.inv(c.T_i_j))
        if landmark != query:
            by_query.setdefault(query, []).append((k, landmark, se2_params(T), c.belief))
    history = np.empty((n, m, 3))
    seconds = np.zeros(n)
    accepted = np.zeros(len(graph.loops), dtype=bool)
    run = MclRun(history, [], accepted, seconds)
    tick = time.perf_counter()
    particles = se2_params(graph.poses[0]) + rng.standard_normal((m, 3)) * _START_SIGMAS
    history[0] = particles
    seconds[0] = time.perf_counter() - tick
    inv_var = 1.0 / config.mcl_sigma**2
    gate = config.mcl_gate**2
    for k in range(1, n):
        tick = time.perf_counter()
        u, chol = chain[k - 1]
        particles = compose(particles, u + rng.standard_normal((m, 3)) @ chol.T)
        for index, landmark, t, belief in by_query.get(k, ()):
            if config.mcl_landmark == "particle":
                marks = history[landmark][run.ancestors(landmark)]
            else:
                marks = np.broadcast_to(_mean_pose(history[landmark]), (m, 3))
            expected = compose(marks, np.broadcast_to(t, (m, 3)))
            v = expected[:, :2] - particles[:, :2]
            mahalanobis = (v * v).sum(axis=1) * inv_var
            if mahalanobis.min() > gate:
                continue
            h2 = 2.0 * (1.0 - belief)  # squared descriptor difference of unit-norm vectors
            log_w = -mahalanobis - h2 / config.mcl_descriptor_sigma**2
            weights = np.exp(log_w - log_w.max())
            indices = systematic_resample(weights, rng)
            particles = particles[indices]
            run.events.append((k, indices))
            accepted[index] = True
        history[k] = particles
        seconds[k] = time.perf_counter() - tick
    return run


def graph_error(graph: PoseGraph, poses: np.ndarray) -> float:
    """``0.5 sum e^T Omega e`` at planar ``poses`` (N, 3, 3); e: (x, y, theta) of the error."""
    total = 0.0
    for c in graph.constraints:
        if c.kind == "prior":
            continue
        e = se2_params(relative(c.T_i_j, relative(poses[c.i], poses[c.j])))
        total += 0.5 * float(e @ c.information @ e)
    return total


def localize(graph: PoseGraph, config: BackendConfig | None = None) -> OptimizationResult:
    """The MCL back end as an ``OptimizationResult`` (poses: the smoothed means, see the module docstring).

    ``loop_weights`` and ``loop_accepted`` say which loops passed the gate (1 / 0);
    ``loop_residuals`` are the loops' Mahalanobis norms at the result; ``iterations`` counts the
    resamplings; ``seconds`` is the filter's wall time.
    """
    config = config if config is not None else BackendConfig(solver="mcl")
    start = time.perf_counter()
    run = run_mcl(graph, config)
    params = run.smoothed()
    poses = se2(params[:, 0], params[:, 1], params[:, 2])
    seconds = time.perf_counter() - start
    residuals = np.array(
        [float(np.sqrt(max(2.0 * graph_error(graph.with_constraints([c]), poses), 0.0))) for c in graph.loops]
    )
    return OptimizationResult(
        poses=poses,
        loop_weights=run.accepted.astype(np.float64),
        loop_accepted=run.accepted.copy(),
        loop_residuals=residuals,
        iterations=len(run.events),
        initial_error=graph_error(graph, graph.poses),
        final_error=graph_error(graph, poses),
        seconds=seconds,
        robust="mcl",
    )
