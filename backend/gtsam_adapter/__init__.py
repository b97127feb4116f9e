"""Solve a :class:`~backend.pose_graph.PoseGraph` with GTSAM; the only package that imports gtsam.

The plain graph becomes a ``NonlinearFactorGraph`` (``BetweenFactorPose2/3`` per odometry and
loop constraint, ``PriorFactorPose2/3`` per prior, Gaussian noise from each information matrix)
plus ``Values`` at ``PoseGraph.poses``; the solution comes back as numpy ``(N, 3, 3)`` /
``(N, 4, 4)``. A graph without a prior is anchored by a tight prior (sigma ``ANCHOR_SIGMA``) on
node 0 at its initial pose.

Robust options (``SINGLE_SOLVE_OPTIONS``)
-----------------------------------
The default ``"staged"`` option is not here: it is ``backend.staged``, a sequence of the solves
below (DCS, then least squares) on loops it chooses.

``"none"``
    Batch Levenberg--Marquardt, every loop kept (weight 1, accepted).
``"huber"``, ``"cauchy"``
    Loop factors wrapped in ``noiseModel.Robust`` with that m-estimator; odometry and priors stay
    Gaussian; Levenberg--Marquardt. The kernel width ``k`` is in Mahalanobis units (the norm of
    the whitened error of the whole factor) and defaults to ``sqrt(chi2.ppf(p, d))`` with
    ``p = inlier_probability`` (0.99) and ``d`` the factor dimension: 3.37 for SE(2), 4.10 for
    SE(3). The textbook constants (Huber 1.345, Cauchy 1.0) are for a *scalar* residual; our
    residual is the norm of a d-vector, whose inlier distribution is chi with d degrees of
    freedom (mean about sqrt(d)), so Cauchy 1.0 would give 80 % of correct SE(2) loops a weight
    below 0.5. With the chi-square width, a correct loop is fitted by plain least squares
    (Huber) or keeps weight >= 0.5 (Cauchy: ``w = 1 / (1 + (r/k)^2)``) with probability ``p``.
    ``loop_weights`` are ``mEstimator.weight(r)`` at the solution, ``r`` the whitened error
    norm of the (belief-scaled) loop factor; accepted means weight >= 0.5.
``"dcs"``
    Dynamic covariance scaling (Agarwal et al. 2013) as gtsam's ``mEstimator.DCS`` on the loop
    factors, ``Phi = dcs_phi`` (default 1.0, the paper's value) in squared Mahalanobis units.
    Measured in gtsam 4.3: ``weight(r) = s^2`` with ``s = min(1, 2 Phi / (Phi + r^2))``.
    ``loop_weights`` are the scale ``s``; accepted means ``r^2 <= chi2.ppf(p, d)`` (the loop fits
    at the solution, GNC's gate).
``"switchable"``
    Switchable constraints (Suenderhauf & Protzel 2012): a scalar switch ``s`` per loop, the loop
    error multiplied by ``s`` (linear switch function) in a ``gtsam.CustomFactor``, and a Gaussian
    switch prior ``N(belief, SWITCH_PRIOR_SIGMA^2)`` (sigma 1, the paper's value). At a solution
    ``s = belief / (1 + sigma^2 r^2)`` (r the loop's Mahalanobis residual), so ``s`` stays in
    [0, 1] without clamping. ``loop_weights`` are ``s``; accepted means
    ``s >= belief / (1 + chi2.ppf(p, d))``: the same chi-square gate as GNC and DCS.
    DCS and switches judge each loop at the current estimate: from an initial guess whose drift
    gives the correct loops residuals far above the gate (measured: ring, and a square walk
    with heading bias) they switch the correct loops off at once and stay at the odometry.
    The solve is gtsam's Levenberg--Marquardt loop run from Python (``solvers._python_lm``; same
    steps, same result to the bit, measured), because inside gtsam's C++ loop pybind11 hands each
    ``CustomFactor`` callback a *copy* of the whole ``Values`` (measured: 90 us a call at 1000
    variables, 690 us at 4000), which made a switchable iteration cost O(variables x loops).
``"gnc"``, ``"gnc-gm"``
    ``gtsam.GncLMOptimizer`` with the truncated-least-squares or Geman--McClure loss; odometry
    and prior factors (the anchor included) are known inliers. GNC's inlier threshold is a cost
    threshold on the factor error ``0.5 * r^2``: ``setInlierCostThresholdsAtProbability(p)``
    sets ``0.5 * chi2.ppf(p, d)`` per factor (measured in gtsam 4.3: 5.672 for d = 3 and
    8.406 for d = 6 at p = 0.99, which is also gtsam's default). ``loop_weights`` are
    ``getWeights()`` (computed at GNC's last iterate); accepted means weight > 0.5. TLS weights
    end binary. Geman--McClure's end at ``(c / (c + 0.5 r^2))^2`` for threshold ``c``, so
    weight > 0.5 is a stricter gate, ``0.5 r^2 < 0.414 c``: r < 2.17 for SE(2), 2.64 for SE(3).
Outlier rejection
    A stage before the solve (``backend.rejection``, e.g. PCM) passes ``keep``: loops it
    rejected are left out of the factor graph (weight 0, not accepted); their residuals are
    still reported at the solution. The ``"pcm+NAME"`` spelling lives in ``backend.solve``.

Belief
------
A constraint's ``belief`` (prior probability that a loop is correct) is the switch prior mean
(and initial switch value) for ``"switchable"``; for ``"dcs"`` it scales ``Phi`` (``Phi *
max(belief, MIN_BELIEF)``: DCS is the closed form of a switch prior whose precision is ``Phi``).
It scales the information of loop factors for ``"none"``, ``"huber"`` and ``"cauchy"``
(``information * max(belief, MIN_BELIEF)``: a loop believed half as much counts half as much;
the floor keeps the noise model positive definite). GNC ignores it: GNC decides inlier or
outlier from the residuals alone, and scaling the information would *raise* the chance that a
doubtful loop passes the chi-square gate. Odometry and prior beliefs are not used.

Errors and residuals
--------------------
``initial_error``, ``final_error`` and ``loop_residuals`` are measured on the *reference*
Gaussian graph (stated information, no kernel, no belief scaling, anchor included), so they
compare across options; ``loop_residuals`` are the Mahalanobis norms ``sqrt(2 * error)``.

GNC stopping
------------
GNC's relative cost tolerance is ``GNC_COST_TOL`` (1e-8) instead of gtsam's 1e-5, which was
measured to stop GNC-TLS after 3 iterations with every loop weight near 0 (all loops rejected)
when every loop starts far from consistent. GNC's own iteration limit stays at gtsam's 100.
In the measured runs GNC-TLS stopped when its weights were binary (``weightsTol`` 1e-4) and
GNC-GM stops when its control parameter reaches 1: the cost tolerance is not what makes GNC
slow. What does: gtsam starts every GNC step's LM solve at the *initial* values, and from a
drifted initial guess each solve takes tens of iterations (measured, manhattan + 100 outliers:
28 GNC steps, 643 LM iterations, 884 linear solves, 30 s; with 1000 outliers each linear solve
costs ~0.4 s instead of ~0.035 s). Measured there and kept out
(``scripts/bench_solver_speed.py``): an inner relative tolerance of 1e-4 or at most 20 inner
iterations (1.35x faster) and warm-starting each step at the previous solution (1.8x) change the
accept / reject decisions (one more correct loop kept; warm starts on manhattan + 1000: 8 wrong
loops accepted, ATE 26 m against 12 m); 1e-5 keeps them but gains only 1.25x.

Iterations
----------
Levenberg--Marquardt iterations (accepted steps) for ``"none"``, the kernels and switches; for
GNC the outer GNC iterations (each a full LM solve; 0 when GNC stops at once because every loop
already fits), which gtsam 4.3 reports only in its verbose summary: it is read from file
descriptor 1 during the solve (so other output of the process in that window is swallowed), and
is -1 if fd 1 cannot be redirected. A robust option on a graph without loops is a plain LM solve.

Incremental
-----------
``optimize_incremental`` adds node k with every constraint whose larger index is k, one iSAM2
update per node (Gauss--Newton steps, ``relinearizeThreshold`` 0.01 and ``relinearizeSkip`` 1
by default, as gtsam's City10000 example), then runs ``final_updates`` extra updates without new
factors so the last relinearisations settle. Kernels ("none", "huber", "cauchy", "dcs") live in
the factors; switchable and GNC need the batch solver. A loop may join later than its larger
end (``loop_entry``, -1: not during the pass), and after the pass a ``revise`` callback may swap
the loop factors for plain Gaussian ones of the loops it names (iSAM2 factor removal), as
``backend.staged.solve_staged_incremental`` does.

Modules
-------
``factors``
    ``PoseGraph`` constraints as gtsam factors, noise models and kernels: ``build`` returns the
    ``Problem`` (solve graph, reference graph, initial values) that the solvers work on; the
    Gaussian factors of the latest graph are kept for the next build on the same constraints.
``solvers``
    Levenberg--Marquardt (gtsam's, or ``_python_lm`` for switchable graphs) and GNC.
``batch``
    ``optimize`` and the per-loop weights, flags and residuals of its result.
``incremental``
    ``optimize_incremental`` (iSAM2).
"""

from loopgraph.backend.gtsam_adapter.batch import SINGLE_SOLVE_OPTIONS, optimize
from loopgraph.backend.gtsam_adapter.example_data import example_data_file
from loopgraph.backend.gtsam_adapter.factors import ANCHOR_SIGMA, MIN_BELIEF, SWITCH_PRIOR_SIGMA, kernel_width
from loopgraph.backend.gtsam_adapter.incremental import INCREMENTAL_KERNELS, optimize_incremental
from loopgraph.backend.gtsam_adapter.solvers import GNC_COST_TOL

__all__ = [
    "SINGLE_SOLVE_OPTIONS",
    "INCREMENTAL_KERNELS",
    "ANCHOR_SIGMA",
    "MIN_BELIEF",
    "GNC_COST_TOL",
    "SWITCH_PRIOR_SIGMA",
    "example_data_file",
    "kernel_width",
    "optimize",
    "optimize_incremental",
]
