"""The ``"staged"`` robust option: choose the loops first, then solve plain least squares on them.

Why stages. What decides whether a robust solver keeps the correct loops is the estimate it
judges them at (``docs/benchmarks/robust.md``): at a dead-reckoned initial guess a correct loop
can be as far off as a wrong one, so DCS and switches drop it, while GNC starts from the least-
squares solve of *every* loop, which 1000 random wrong loops pull far from the truth. Here each
stage hands the next fewer wrong loops or a better estimate:

1. **Local support** (``backend.local_support``): loops that a neighbouring loop or the
   odometry between their ends agrees with. No solve; it removes most random and local wrong
   loops (not wrong loops planted in consistent groups) and keeps 98-100 % of the correct ones.
2. **DCS at the chi-square Phi on the supported loops**, from the initial guess: ``Phi =
   chi2.ppf(p, d)``, the gate of a d-dof residual, where the paper's Phi = 1 switches off a
   correct loop that the drift of a dead-reckoned guess put a few sigma off (measured, clean
   ring: Phi = 1 keeps no loop, Phi = 11.3 all). When the supported loops fit its solution as
   correct loops would (no more misses of the gate ``chi2.ppf(p, d)`` than chance gives:
   ``_as_expected``), the loops it confirms (step 2a) are settled (step 4) from there, with
   the loops that nearly fit it on trial in the first solve. On an outlier-free graph this is
   the whole cost: one DCS solve and one or two warm least-squares solves.

   2a. **Confirmed loops** (``_confirmed``): the loops that fit a hypothesis, less the
   supported ones whose local support does not fit it too. A supported loop shaped the
   solution it is judged at; where few other loops hold its ends it bends the trajectory until
   it fits (ringCity + 1000 grouped wrong loops, seed 2: one loop of a group at r^2 0.01, its
   nine agreeing neighbours at 137 to 6129), so its fit is evidence only beside an agreeing
   neighbour that fits as well (or, for a short loop, the odometry).
3. Otherwise a second hypothesis, DCS with the paper's ``Phi = 1`` on the supported loops (what
   holds when the initial guess is already good and supported wrong loops are many, as on
   Manhattan). Each hypothesis's confirmed loops are solved by least squares from the initial
   guess and settled; the one with the lower truncated least-squares cost wins (``_tls_cost``:
   a dropped loop costs the gate, so dropping correct loops costs, and so does the strain of
   wrong loops bent into fitting; the number of loops kept alone chose wrongly on Manhattan,
   where 2 wrong loops of a group fit beside all but one correct loop).

   3a. If neither keeps any loop, least squares of the supported loops is a third hypothesis,
   settled from its own solution and chosen by the same cost: when every loop is in one or two
   places and the dead-reckoned guess is far from all of them, DCS switches each off from the
   start while least squares fits them all (CSAIL with ``laser-bayes``'s tracking: 12 correct
   loops, r^2 1300-6500 under DCS at the gate, 0.0-0.2 at least squares). Only then: on the
   benchmark graphs the DCS hypotheses always keep loops, so their cells are untouched.
4. **Settle**: least squares on the kept loops, then the loops that fit this solution are kept
   and the solve is repeated (warm) until the kept set no longer changes (at most
   ``SETTLE_ROUNDS`` solves). Loops that nearly fit are tried once (``NEAR``): without its 37
   unsupported loops the clean Manhattan solve lands at 1.6x the ATE, and 2 of them miss the
   gate there; a trial that makes a fitting loop miss is undone. A loop left out in step 2a
   rejoins here only if it fits (or nearly fits) a solution it did not shape. Step 2a's rule
   holds in every round, with one exception: a supported loop whose agreeing neighbours all
   miss still stays if its fit refutes them, i.e. it would miss the gate had one of them been
   right (a neighbour's discrepancy seen through this loop's own covariance exceeds the gate;
   ``_Backing.refutes_support``). A loop that states a loose pose fits whichever of the two
   holds, so its fit is no evidence (Freiburg 079 with ``laser-bayes``'s tracking: of a chain of
   20 loops all 3.4-3.5 m off, 19 miss the gate and the one that states 1.3 m sigmas fits at
   r^2 5.0; its neighbours' discrepancies through its covariance are r^2 4.9-5.3, so it goes,
   issue 20). Without the exception the rule also dropped isolated correct loops whose only
   agreeing neighbours were wrong ones (Manhattan + 1000 random, seed 2: one such loop, ATE
   1.22x the clean solve); theirs are r^2 147 and more.

The answer is a least-squares solve of the kept loops, the same kind of solve as the
outlier-free reference: warm from the DCS solution after step 2, from the initial guess in
step 3.

Deviation from the papers: DCS (Agarwal et al. 2013) uses Phi = 1 and keeps the DCS solution;
here DCS only proposes which loops fit, and the answer is a plain least-squares solve of those.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from scipy.stats import chi2

from loopgraph.backend.config import STAGED
from loopgraph.backend.local_support import LocalAgreement, local_agreement, support_times, supported_within
from loopgraph.backend.pcm import world_discrepancies
from loopgraph.backend.pose_graph import OptimizationResult, PoseGraph
from loopgraph.frontend.geometry import se2_log, se3_log

__all__ = [
    "NEAR",
    "SETTLE_ROUNDS",
    "SUPPORT_WINDOW",
    "PAPER_PHI",
    "solve_staged",
    "solve_staged_incremental",
]

SETTLE_ROUNDS = 4
"""Largest number of least-squares solves in one settle (step 4)."""

NEAR = 4.0
"""A loop whose squared residual is within this many gates (twice the gate's Mahalanobis radius)
is tried once in the settle. Measured on manhattan (seed 0, 1000 wrong loops of each kind) at
the least-squares solve of the supported correct loops: the two correct loops that did not fit
had r^2 13.4 and 17.9 (gate 11.3), the wrong ones 64 and more (local), 118 (random)."""

SUPPORT_WINDOW = 20
"""Local support's window [nodes] (``local_support``)."""

PAPER_PHI = 1.0
"""DCS Phi of Agarwal et al. (2013), the second hypothesis (step 3)."""


def _fits(result: OptimizationResult, gate: float) -> np.ndarray:
    return result.loop_residuals**2 <= gate


@dataclasses.dataclass(frozen=True)
class _Backing:
    """Local support as the stages ask it: ``agreement`` of the ``graph``'s loops (None without an
    odometry chain: every loop stands alone) and the loops it ``supported`` before any solve."""

    graph: PoseGraph
    agreement: LocalAgreement | None
    supported: np.ndarray

    def backed(self, loops: np.ndarray, poses: np.ndarray | None = None, gate: float = 0.0) -> np.ndarray:
        """``loops`` less the supported ones without an agreeing neighbour among ``loops`` (a
        short loop's support is the odometry; an unsupported loop was judged alone). Given the
        solution ``poses`` (the settle), such a loop stays if its fit refutes its support
        (``refutes_support``)."""
        if self.agreement is None:
            return loops
        kept = loops & (supported_within(self.agreement, loops) | ~self.supported)
        alone = np.flatnonzero(loops & ~kept)
        if poses is not None and alone.size:
            kept[alone[self.refutes_support(alone, poses, gate)]] = True
        return kept

    def refutes_support(self, loops: np.ndarray, poses: np.ndarray, gate: float) -> np.ndarray:
        """Whether each loop of ``loops`` (positions, shape (K,)) would miss the gate had one of
        its agreeing neighbours been right, shape (K,) bool: some neighbour's discrepancy at
        ``poses``, seen through this loop's own covariance (both in the world frame,
        ``pcm.world_discrepancies``), exceeds ``gate``. Such a loop's fit is evidence against
        that neighbour, not one a loose loop gives whatever the solution."""
        a, b = self.agreement.a, self.agreement.b
        own = np.concatenate([a, b])
        other = np.concatenate([b, a])
        mine = np.isin(own, loops)
        own, other = own[mine], other[mine]
        _, _, D, W = world_discrepancies(self.graph, poses)
        log = se2_log if D.shape[-1] == 3 else se3_log
        e = log(D[other])
        r2 = np.einsum("ki,ki->k", e, np.linalg.solve(W[own], e[..., None])[..., 0])
        refuted = np.zeros(len(self.graph.loops), dtype=bool)
        refuted[own[r2 > gate]] = True
        return refuted[loops]


def _backing(graph: PoseGraph, allowed: np.ndarray, probability: float) -> _Backing:
    try:
        agreement = local_agreement(graph, SUPPORT_WINDOW, probability)
    except ValueError:  # no complete odometry chain: nothing to judge locally against
        return _Backing(graph, None, allowed.copy())
    supported = supported_within(agreement, np.ones(len(allowed), dtype=bool)) & allowed
    return _Backing(graph, agreement, supported)


def _next_keep(result: OptimizationResult, allowed: np.ndarray, tried: np.ndarray, gate: float,
               backing: _Backing) -> np.ndarray | None:  # fmt: skip
    """The settle's rule: the loops that fit ``result``, plus those that nearly fit and were not
    tried yet (marked in ``tried``), each supported one beside an agreeing neighbour of that set
    or with a fit that refutes its support (``_Backing.backed``); None when that is what
    ``result`` already holds."""
    r2 = result.loop_residuals**2
    fits = (r2 <= gate) & allowed
    near = (r2 <= NEAR * gate) & allowed & ~tried & ~fits
    keep = backing.backed(fits | near, result.poses, gate)
    near &= keep
    if np.array_equal(keep, result.loop_accepted) and not near.any():
        return None
    tried |= near
    return keep


def _settle(graph: PoseGraph, poses: np.ndarray, keep: np.ndarray, allowed: np.ndarray, gate: float,
            backing: _Backing, solve,
            fitted: np.ndarray | None = None) -> tuple[OptimizationResult, int]:  # fmt: skip
    """Step 4: least squares on ``keep`` from ``poses``, then re-solve (warm) on the loops that
    fit until stable.

    Each round keeps the loops that fit the last solution, and tries once each loop that nearly
    fits (``r^2 <= NEAR * gate``): a correct loop can be what pulls the estimate the last way to
    where it fits. A trial that makes a loop which fitted before miss the gate is undone (a wrong
    loop bent the trajectory to fit). ``fitted``, when given, are the loops of ``keep`` that fit
    where ``poses`` came from, the others near loops on trial in the first solve: undone, the
    first solve is of ``fitted`` (this saves a solve when the proposal is close to least squares).
    Returns the last solve (its kept set is the loops that fit it, unless the rounds ran out) and
    the iterations of the solves.
    """
    start = graph.with_poses(poses)
    result = solve(start, "none", keep=keep)
    iterations, tried = result.iterations, keep.copy()
    if fitted is not None and np.any(keep & ~fitted) and np.any(fitted & ~_fits(result, gate)):
        result = solve(start, "none", keep=fitted)
        iterations += result.iterations
    for _ in range(SETTLE_ROUNDS):
        before = _fits(result, gate) & allowed
        keep = _next_keep(result, allowed, tried, gate, backing)
        if keep is None:
            break
        trial = solve(graph.with_poses(result.poses), "none", keep=keep)
        iterations += trial.iterations
        if np.any(keep & ~before) and np.any(before & ~_fits(trial, gate)):
            continue  # undone: the near loops stay tried, the last solution stands
        result = trial
    return result, iterations


def _confirmed(hypothesis: OptimizationResult, allowed: np.ndarray, backing: _Backing,
               gate: float) -> np.ndarray:  # fmt: skip
    """The loops a hypothesis (a DCS solve of the supported loops) confirms (step 2a of the
    module docstring): those that fit it, less the supported ones without an agreeing neighbour
    that fits too (``_Backing.backed``). The unsupported loops were not in the DCS solve, so
    their fit stands. Without local evidence every fit counts.

    Why: measured on ringCity + 1000 grouped wrong loops (seed 2), least squares with the one
    wrong loop that fitted costs only 2.3 more than without it (the gate's cost of dropping it
    is 5.7), so no per-loop cost test refutes it; its nine neighbours of the same group, which
    the solution refutes, are the only evidence against it.
    """
    return backing.backed(_fits(hypothesis, gate) & allowed)


def solve_staged(
    graph: PoseGraph,
    *,
    keep: np.ndarray | None = None,
    inlier_probability: float = 0.99,
    max_iterations: int = 100,
    relative_error_tol: float = 1e-6,
) -> OptimizationResult:
    """Solve a pose graph with the staged robust option (see the module docstring).

    Parameters
    ----------
    graph : PoseGraph
        As for ``gtsam_adapter.optimize``. Without an odometry constraint ``k -> k+1`` for every
        node, local support is skipped (every loop counts as supported).
    keep : ndarray, shape (L,), bool, optional
        Loops an outlier-rejection stage kept; the others are never kept. Default: every loop.
    inlier_probability : float
        Chi-square probability ``p`` of the gate and of local support.
    max_iterations, relative_error_tol
        Of each Levenberg--Marquardt solve.

    Returns
    -------
    OptimizationResult
        The final least-squares solve: ``loop_accepted`` the kept loops (weight 1, others 0);
        ``iterations`` and ``seconds`` summed over every stage; ``robust`` is ``"staged"``.
    """
    from loopgraph.backend.gtsam_adapter import optimize

    def solve(g: PoseGraph, robust: str, **options) -> OptimizationResult:
        return optimize(g, robust, max_iterations=max_iterations, relative_error_tol=relative_error_tol,
                        inlier_probability=inlier_probability, **options)  # fmt: skip

    tick = time.perf_counter()
    n_loops = len(graph.loops)
    allowed = np.ones(n_loops, dtype=bool) if keep is None else np.asarray(keep, dtype=bool).reshape(n_loops)
    gate = float(chi2.ppf(inlier_probability, graph.dim))
    backing = _backing(graph, allowed, inlier_probability)
    supported = backing.supported
    first = solve(graph, "dcs", dcs_phi=gate, keep=supported)
    iterations = first.iterations
    if _as_expected(
        first.loop_residuals[supported] ** 2, gate, inlier_probability
    ):  # nothing contradicts the loops: settle warm from the DCS solution, its near loops on trial
        confirmed = _confirmed(first, allowed, backing, gate)
        near = (first.loop_residuals**2 <= NEAR * gate) & allowed & ~_fits(first, gate)
        result, more = _settle(graph, first.poses, confirmed | near, allowed, gate, backing, solve,
                               fitted=confirmed)  # fmt: skip
        return _finished(result, iterations + more, tick)
    best = None
    for hypothesis in (first, solve(graph, "dcs", dcs_phi=PAPER_PHI, keep=supported)):
        confirmed = _confirmed(hypothesis, allowed, backing, gate)
        # from the initial guess
        result, more = _settle(graph, graph.poses, confirmed, allowed, gate, backing, solve)
        iterations += (hypothesis.iterations if hypothesis is not first else 0) + more
        cost = _tls_cost(result, allowed, gate)
        if best is None or cost < best[0]:
            best = (cost, result)
    if not best[1].loop_accepted.any() and supported.any():
        # step 3a: neither DCS hypothesis kept a loop, so least squares of the supported loops is
        # the last hypothesis (what GNC starts from, without the unsupported loops), chosen by the
        # same cost. Where every loop is in one or two places and the dead-reckoned guess is far
        # from all of them, DCS switches each off from the start (CSAIL, laser-bayes with its
        # tracking: 12 correct loops at r^2 1300-6500 under DCS, 0.0-0.2 at this solve).
        hypothesis = solve(graph, "none", keep=supported)
        confirmed = _confirmed(hypothesis, allowed, backing, gate)
        result, more = _settle(graph, hypothesis.poses, confirmed, allowed, gate, backing, solve)
        iterations += hypothesis.iterations + more
        if _tls_cost(result, allowed, gate) < best[0]:
            best = (_tls_cost(result, allowed, gate), result)
    return _finished(best[1], iterations, tick)


def _as_expected(r2: np.ndarray, gate: float, probability: float = 0.99) -> bool:
    """Whether the misfits among loops with squared residuals ``r2`` could be correct loops' chance.

    A correct loop misses the gate with probability ``q = 1 - probability``: about ``q n`` of
    ``n`` do on a graph whose stated noise is right (City10000: about 107 of 10688 at p =
    0.99); the bound is three binomial standard deviations above that mean, plus one.
    """
    n, q = len(r2), 1.0 - probability
    return int(np.sum(r2 > gate)) <= q * n + 3.0 * np.sqrt(n * q * probability) + 1.0


def _tls_cost(result: OptimizationResult, allowed: np.ndarray, gate: float) -> float:
    """Truncated least-squares cost of a solution: odometry and priors as they are, each allowed
    loop ``0.5 min(r^2, gate)`` (a dropped loop costs the gate), the other loops nothing."""
    r2 = result.loop_residuals**2
    loops = 0.5 * np.sum(np.where(allowed, np.minimum(r2, gate), 0.0))
    return float(result.final_error - 0.5 * np.sum(r2) + loops)


def _finished(result: OptimizationResult, iterations: int, tick: float) -> OptimizationResult:
    seconds = time.perf_counter() - tick
    return dataclasses.replace(result, iterations=iterations, seconds=seconds, robust=STAGED)


def solve_staged_incremental(
    graph: PoseGraph,
    *,
    inlier_probability: float = 0.99,
    relinearize_threshold: float = 0.01,
    relinearize_skip: int = 1,
    final_updates: int = 5,
) -> tuple[OptimizationResult, np.ndarray]:
    """The staged option in time order with iSAM2.

    Each loop joins once local support confirms it (``support_times``: when it arrives, or when
    an agreeing neighbour does), under DCS with ``Phi = chi2.ppf(p, d)`` (the first hypothesis
    of the batch solve); unsupported loops wait. These are the online estimates. After the last
    node the run's loops are decided once more with everything known: ``solve_staged`` on the
    whole graph (from its initial guess) chooses them, iSAM2 then holds exactly those as plain
    Gaussian factors (the others removed), and the settle rule re-checks them at the iSAM2
    estimate (at most ``SETTLE_ROUNDS`` rounds). Why the end decision: in time order a wrong
    loop that arrives before any correct one it contradicts cannot be refuted yet (measured:
    ring + 1000 random wrong loops, 434 nodes and 26 correct loops, the online estimate ends
    at ATE 16.9 m with no correct loop kept, where the batch decision holds at 1.43 m).

    Parameters
    ----------
    graph : PoseGraph
        With an odometry constraint ``k -> k+1`` for every node.
    inlier_probability : float
        Chi-square probability of the gate and of local support.
    relinearize_threshold, relinearize_skip, final_updates
        As for ``gtsam_adapter.optimize_incremental``.

    Returns
    -------
    result : OptimizationResult
        The settled iSAM2 estimate; ``loop_accepted`` the kept loops; ``robust`` ``"staged"``.
    step_seconds : ndarray, shape (N,)
        Wall time of each node's update [s].
    """
    from loopgraph.backend.gtsam_adapter import optimize_incremental

    gate = float(chi2.ppf(inlier_probability, graph.dim))
    allowed = np.ones(len(graph.loops), dtype=bool)
    tried = np.ones(len(graph.loops), dtype=bool)  # the batch decision already tried the near loops
    backing = _backing(graph, allowed, inlier_probability)
    rounds = [0]

    def revise(result: OptimizationResult) -> np.ndarray | None:
        rounds[0] += 1
        if rounds[0] > SETTLE_ROUNDS:
            return None
        if rounds[0] == 1:  # the whole run's decision; the kernel factors become Gaussian ones
            return solve_staged(graph, inlier_probability=inlier_probability).loop_accepted
        return _next_keep(result, allowed, tried, gate, backing)

    entry = support_times(graph, SUPPORT_WINDOW, inlier_probability)
    result, steps = optimize_incremental(
        graph,
        "dcs",
        relinearize_threshold=relinearize_threshold,
        relinearize_skip=relinearize_skip,
        final_updates=final_updates,
        inlier_probability=inlier_probability,
        dcs_phi=gate,
        loop_entry=entry,
        revise=revise,
    )
    return dataclasses.replace(result, robust=STAGED), steps
