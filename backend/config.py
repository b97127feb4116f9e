"""The back end's configuration: one frozen dataclass, the ``[backend]`` table of a run config.

Every option of the back end is here: the solver's robust option and its parameters, the
outlier-rejection stage before it, batch or incremental (iSAM2) solving, the odometry noise the
pose graph states and the topological map's place radius.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from loopgraph.backend.rejection import REJECTIONS

__all__ = [
    "BATCH_DEFAULT",
    "INCREMENTAL_DEFAULT",
    "BASE_OPTIONS",
    "SINGLE_SOLVE_OPTIONS",
    "STAGED",
    "INCREMENTAL_KERNELS",
    "INCREMENTAL_OPTIONS",
    "ODOMETRY_NOISES",
    "ROBUST_OPTIONS",
    "BackendConfig",
    "SOLVERS",
    "split_robust",
]

SOLVERS = ("gtsam", "mcl")
"""``[backend] solver``: the GTSAM factor graph, or Monte-Carlo localisation (``backend.mcl``)."""

# The solver's options, here so that they are known without importing gtsam (the adapter uses them).
SINGLE_SOLVE_OPTIONS = ("none", "huber", "cauchy", "gnc", "gnc-gm", "dcs", "switchable")
"""The options ``backend.gtsam_adapter`` solves in one go."""
STAGED = "staged"
"""Local support, DCS at the chi-square Phi, a chi-square gate, least squares (``backend.staged``)."""
BASE_OPTIONS = SINGLE_SOLVE_OPTIONS + (STAGED,)
INCREMENTAL_KERNELS = ("none", "huber", "cauchy", "dcs")
"""The kernels iSAM2 holds in its factors (``gtsam_adapter.optimize_incremental``)."""
INCREMENTAL_OPTIONS = INCREMENTAL_KERNELS + (STAGED,)
ROBUST_OPTIONS = BASE_OPTIONS + tuple(f"pcm+{name}" for name in BASE_OPTIONS)
"""What ``--robust`` accepts: a solver option, or ``pcm+NAME`` for PCM rejection, then ``NAME``."""

BATCH_DEFAULT = STAGED
INCREMENTAL_DEFAULT = STAGED
"""iSAM2's default: the staged option in time order (``backend.staged.solve_staged_incremental``).
Before it, Cauchy was the incremental default (measured with seed 0, ``python
scripts/bench_robust.py --out DIR --graphs city10000 --levels 0 --isam-kernels cauchy dcs``: on
City10000 Cauchy reaches ATE 0.041 m where DCS with Phi = 1 switches 93 % of the correct loops
off); see docs/benchmarks/robust.md for the staged option's figures."""


ODOMETRY_NOISES = ("motion", "fixed")
"""``[backend] odometry_noise``: each increment's covariance from the motion model, or fixed sigmas."""


def _numbers(name: str, values, size: int) -> tuple[float, ...]:
    """``values`` as a tuple of ``size`` floats; a clear error when it is not that."""
    try:
        out = tuple(float(v) for v in values if not isinstance(v, bool))
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {size} numbers, got {values!r}") from None
    if len(out) != size or len(out) != len(values):
        raise ValueError(f"{name} must be {size} numbers, got {values!r}")
    return out


def split_robust(name: str) -> tuple[str, str]:
    """(rejection stage, solver option) of a ``--robust`` spelling: ``"pcm+gnc"`` -> ("pcm", "gnc")."""
    if name not in ROBUST_OPTIONS:
        raise ValueError(f"unknown robust option {name!r}; choose one of {', '.join(ROBUST_OPTIONS)}")
    return ("pcm", name[4:]) if name.startswith("pcm+") else ("none", name)


@dataclass(frozen=True)
class BackendConfig:
    """Parameters of the back end (see ``backend.gtsam_adapter`` for what each option does).

    Attributes
    ----------
    robust : str or None
        Solver option, one of ``BASE_OPTIONS`` (``INCREMENTAL_OPTIONS`` with ``incremental``).
        ``"pcm+NAME"`` is accepted and stored as ``robust = NAME, rejection = "pcm"``. None:
        ``BATCH_DEFAULT``, or ``INCREMENTAL_DEFAULT`` when ``incremental``.
    rejection : str
        Outlier-rejection stage before the solve: ``"none"`` or ``"pcm"`` (``backend.rejection``).
    pcm_probability : float
        Chi-square probability of PCM's pairwise gate.
    incremental : bool
        Solve node by node with iSAM2 instead of batch Levenberg--Marquardt.
    odometry_noise : str
        How each odometry increment's covariance is stated: ``"motion"`` (it follows the
        increment's translation and rotation, plus a systematic heading drift; see
        ``backend.odometry_covariance``; SE(2) odometry only, SE(3) falls back to ``"fixed"``) or
        ``"fixed"`` (``odometry_sigmas`` for every increment, whatever its length). ``solver =
        "mcl"`` always uses ``odometry_sigmas``.
    odometry_sigmas : tuple of float
        ``"fixed"``: standard deviation of one odometry increment (x [m], y [m], theta [rad]);
        with SE(3) odometry, ``(theta, theta, theta, x, y, y)`` for ``(rx, ry, rz, x, y, z)``.
    odometry_alphas : tuple of float
        ``"motion"``: the motion model's ``alpha1`` [rad/rad], ``alpha2`` [rad/m], ``alpha3``
        [m/m], ``alpha4`` [m/rad] (Thrun et al., table 5.6, standard-deviation form).
    odometry_floor_sigmas : tuple of float
        ``"motion"``: deviations added in quadrature to every increment (x [m], y [m], theta
        [rad]), so that a standing robot's increment keeps a positive-definite covariance.
    odometry_heading_drift : float
        ``"motion"``: systematic heading drift of the odometry [rad/m]; 0: none.
    odometry_drift_length : float
        ``"motion"``: path length [m] over which the drift's heading random walk equals
        ``odometry_heading_drift`` times it (``backend.odometry_covariance``).
    heading_bias : bool
        Estimate a constant odometry heading bias [rad/m] from the loops before the solve,
        correct each increment's rotation by it and state its uncertainty in place of the drift
        term (``backend.heading_bias``). Needs ``odometry_noise = "motion"`` and ``solver =
        "gtsam"``; SE(3) odometry is left as it is. Only ``process`` (``build_and_solve``) reads it:
        ``optimize`` on a pose-graph file has no odometry model to correct.
    heading_bias_prior : float
        ``heading_bias``: standard deviation of the bias's zero-mean prior [rad/m].
    heading_bias_alphas : tuple of float
        ``heading_bias``: the motion model's alphas (as ``odometry_alphas``) of the heading random
        walk the estimate weighs the loops with. The default equals ``odometry_alphas``' (three times
        the calibrated model); the calibrated ``(0.01, 0.005, 0.02, 0.002)`` estimates the bias
        closer but keeps wrong-pose loops on Freiburg 079 (docs/benchmarks/robust.md, "Odometry
        heading bias").
    max_iterations : int
        Levenberg--Marquardt iteration limit (per LM solve inside GNC).
    relative_error_tol : float
        LM stops when the relative decrease of the error falls below this.
    inlier_probability : float
        Chi-square probability of the inlier gate (GNC thresholds, kernel widths, acceptance).
    kernel_k : float or None
        Huber / Cauchy width [Mahalanobis units]; None: the chi-square width.
    dcs_phi : float
        DCS ``Phi`` [squared Mahalanobis units].
    relinearize_threshold : float
        iSAM2 relinearisation threshold [m, rad] (``incremental`` only).
    relinearize_skip : int
        iSAM2 checks for relinearisation every this many updates.
    final_updates : int
        Extra iSAM2 updates after the last node.
    place_radius : float
        Radius of a place of the topological map [m].
    solver : str
        ``"gtsam"`` (the factor graph, every option above) or ``"mcl"``: Monte-Carlo
        localisation updated only at loop closures (``backend.mcl``, Payá et al.), which uses
        ``odometry_sigmas`` and the ``mcl_*`` and ``particles`` options and ignores the solver's.
    particles : int
        MCL: number of particles.
    mcl_seed : int
        MCL: seed of every draw.
    mcl_sigma : float
        MCL: sigma of eq. 3's landmark term [m].
    mcl_descriptor_sigma : float
        MCL: sigma of eq. 3's descriptor term [descriptor distance].
    mcl_gate : float
        MCL: a loop whose landmark is farther than this many ``mcl_sigma`` from every particle
        is rejected.
    mcl_landmark : str
        MCL: ``"particle"`` (each particle's own landmark estimate) or ``"mean"`` (one position).
    """

    robust: str | None = None
    rejection: str = "none"
    pcm_probability: float = 0.99
    incremental: bool = False
    odometry_noise: str = "motion"
    odometry_sigmas: tuple[float, float, float] = (0.02, 0.02, 0.01)
    # chosen leave-one-out on the CARMEN logs and the synthetic world (docs/benchmarks/robust.md,
    # "Odometry noise in process"; scripts/bench_odometry_noise.py)
    odometry_alphas: tuple[float, float, float, float] = (0.03, 0.015, 0.06, 0.006)
    odometry_floor_sigmas: tuple[float, float, float] = (0.001, 0.001, 0.0005)
    odometry_heading_drift: float = 0.003
    odometry_drift_length: float = 50.0
    heading_bias: bool = False
    heading_bias_prior: float = 0.01
    heading_bias_alphas: tuple[float, float, float, float] = (0.03, 0.015, 0.06, 0.006)
    max_iterations: int = 100
    relative_error_tol: float = 1e-6
    inlier_probability: float = 0.99
    kernel_k: float | None = None
    dcs_phi: float = 1.0
    relinearize_threshold: float = 0.01
    relinearize_skip: int = 1
    final_updates: int = 5
    place_radius: float = 1.5
    solver: str = "gtsam"
    particles: int = 200
    mcl_seed: int = 0
    mcl_sigma: float = 0.5
    mcl_descriptor_sigma: float = 0.1
    mcl_gate: float = 3.0
    mcl_landmark: str = "particle"

    def __post_init__(self) -> None:
        self._check_mcl()
        robust = self.robust
        if robust is None:
            robust = INCREMENTAL_DEFAULT if self.incremental else BATCH_DEFAULT
        rejection, base = split_robust(robust)
        if rejection != "none":
            if self.rejection not in ("none", rejection):
                raise ValueError(f"robust {robust!r} and rejection {self.rejection!r} disagree")
            object.__setattr__(self, "rejection", rejection)
        object.__setattr__(self, "robust", base)
        self._check_odometry()
        if self.rejection not in REJECTIONS:
            raise ValueError(f"unknown rejection {self.rejection!r}; choose one of {', '.join(REJECTIONS)}")
        if self.incremental and base not in INCREMENTAL_OPTIONS:
            raise ValueError(
                f"robust {base!r} has no incremental form; with incremental choose one of "
                f"{', '.join(INCREMENTAL_OPTIONS)}"
            )
        if self.incremental and self.rejection != "none":
            raise ValueError("outlier rejection runs on the whole graph; it needs incremental = false")
        if self.max_iterations < 1 or self.place_radius <= 0:
            raise ValueError("max_iterations must be >= 1 and place_radius > 0")
        for name in ("pcm_probability", "inlier_probability"):
            if not 0.0 < getattr(self, name) < 1.0:
                raise ValueError(f"{name} must be in (0, 1), got {getattr(self, name)}")
        if self.kernel_k is not None and not self.kernel_k > 0:
            raise ValueError(f"kernel_k must be positive, got {self.kernel_k}")
        if not self.dcs_phi > 0 or not self.relative_error_tol > 0:
            raise ValueError("dcs_phi and relative_error_tol must be positive")
        if self.relinearize_skip < 1 or self.final_updates < 0 or not self.relinearize_threshold > 0:
            raise ValueError("relinearize_skip must be >= 1, final_updates >= 0, relinearize_threshold > 0")

    def _check_odometry(self) -> None:
        if self.odometry_noise not in ODOMETRY_NOISES:
            raise ValueError(
                f"unknown odometry_noise {self.odometry_noise!r}; choose one of {', '.join(ODOMETRY_NOISES)}"
            )
        for name, size, positive in (
            ("odometry_sigmas", 3, True),
            ("odometry_alphas", 4, False),
            ("odometry_floor_sigmas", 3, True),
            ("heading_bias_alphas", 4, False),
        ):
            values = _numbers(name, getattr(self, name), size)
            if any(not np.isfinite(v) or v < 0 or (positive and v == 0) for v in values):
                kind = "positive" if positive else "finite and >= 0"
                raise ValueError(f"{name} must be {size} numbers, each {kind}, got {getattr(self, name)}")
            object.__setattr__(self, name, values)
        for name in ("odometry_heading_drift", "odometry_drift_length"):
            value = getattr(self, name)
            number = isinstance(value, int | float) and not isinstance(value, bool)
            if not (number and np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        if not isinstance(self.heading_bias, bool):
            raise ValueError(f"heading_bias must be true or false, got {self.heading_bias!r}")
        prior = self.heading_bias_prior
        number = isinstance(prior, int | float) and not isinstance(prior, bool)
        if not (number and np.isfinite(prior) and prior > 0):
            raise ValueError(f"heading_bias_prior must be a positive number [rad/m], got {prior!r}")
        object.__setattr__(self, "heading_bias_prior", float(prior))
        if self.heading_bias and (self.odometry_noise != "motion" or self.solver != "gtsam"):
            raise ValueError('heading_bias needs odometry_noise = "motion" and solver = "gtsam"')

    def _check_mcl(self) -> None:
        if self.solver not in SOLVERS:
            raise ValueError(f"unknown solver {self.solver!r}; choose one of {', '.join(SOLVERS)}")
        if isinstance(self.particles, bool) or not isinstance(self.particles, int) or self.particles < 1:
            raise ValueError(f"particles must be an integer >= 1, got {self.particles!r}")
        if not (self.mcl_sigma > 0 and self.mcl_descriptor_sigma > 0 and self.mcl_gate > 0):
            raise ValueError("mcl_sigma, mcl_descriptor_sigma and mcl_gate must be positive")
        if self.mcl_landmark not in ("particle", "mean"):
            raise ValueError(f"mcl_landmark must be particle or mean, got {self.mcl_landmark!r}")

    @property
    def label(self) -> str:
        """The ``--robust`` spelling of the rejection and solver pair (``"pcm+gnc"``, ``"cauchy"``)."""
        return f"{self.rejection}+{self.robust}" if self.rejection != "none" else str(self.robust)
