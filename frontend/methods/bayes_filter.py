"""Angeli et al.'s discrete Bayes filter over places (seed 002, eqs. 1-2), as pure functions.

State ``S_t``: "no loop" (index 0 of every vector here, the paper's ``S_t = -1``) or a loop with
place ``j`` (index ``j + 1``), over the places old enough to be candidates.

- Time evolution (eq. 2): from "no loop", stay with ``p_stay`` (Angeli: 0.9), else a loop with
  any place, uniformly; from place ``j``, "no loop" with ``1 - p_loop`` (0.1), else place ``i`` with
  a discretised Gaussian of ``|i - j|`` (std ``sigma`` places, cut at 3 sigma). Places that just
  became candidates start with no mass.
- Likelihood (Angeli): over the scores ``s_i`` of the candidate places, with mean ``mu`` and
  standard deviation ``sigma_s``, ``L_i = (s_i - sigma_s) / mu`` when ``s_i >= mu + sigma_s``, else
  1; "no loop" gets ``mu / sigma_s + 1`` (large when no place stands out).
- Update (eq. 1): posterior proportional to likelihood times prior.
- Local integral (seed 002, sec. 3.3): runs of consecutive places whose posterior exceeds a
  floor just above the no-loop leak are each replaced by one peak at their most probable place
  holding the run's total mass; the decision threshold applies to these peaks.
"""

from __future__ import annotations

import numpy as np

__all__ = ["gaussian_kernel", "time_evolution", "likelihood", "bayes_update", "local_integral"]


def gaussian_kernel(sigma: float) -> np.ndarray:
    """Discretised Gaussian over offsets ``-3 sigma .. 3 sigma``, shape (2k + 1,), sums to 1."""
    k = max(1, int(np.ceil(3.0 * sigma)))
    g = np.exp(-0.5 * (np.arange(-k, k + 1) / sigma) ** 2)
    return g / g.sum()


def time_evolution(
    posterior: np.ndarray, places: int, kernel: np.ndarray, p_stay: float = 0.9, p_loop: float = 0.9
) -> np.ndarray:
    """The prior ``p(S_t | z^{t-1})`` (eq. 2), shape (1 + places,), sums to 1.

    Parameters
    ----------
    posterior : ndarray, shape (1 + M,)
        Previous posterior, ``M <= places`` (new candidate places are appended with zero mass).
    places : int
        Candidate places now.
    kernel : ndarray, shape (2k + 1,)
        ``gaussian_kernel``.
    p_stay, p_loop : float
        ``p(no loop | no loop)`` and ``p(some loop | loop)``.
    """
    prev = np.zeros(1 + places)
    prev[: len(posterior)] = posterior
    prior = np.empty_like(prev)
    loop_mass = prev[1:].sum()
    prior[0] = p_stay * prev[0] + (1.0 - p_loop) * loop_mass
    if places:
        k = (len(kernel) - 1) // 2
        spread = np.convolve(prev[1:], kernel)[k : k + places]  # "same" even when places < kernel
        prior[1:] = (1.0 - p_stay) * prev[0] / places + p_loop * spread
    return prior / prior.sum()


def likelihood(scores: np.ndarray) -> np.ndarray:
    """Angeli's likelihood from the places' scores, shape (1 + M,), no-loop first, all >= 1.

    Parameters
    ----------
    scores : ndarray, shape (M,), >= 0
    """
    s = np.asarray(scores, dtype=np.float64)
    out = np.ones(1 + len(s))
    if not len(s):
        return out
    mu, sd = float(s.mean()), float(s.std())
    if mu <= 0 or sd <= 0:
        return out  # no place stands out: the prior decides
    high = s >= mu + sd
    out[1:][high] = (s[high] - sd) / mu
    out[0] = mu / sd + 1.0
    return out


def bayes_update(prior: np.ndarray, lik: np.ndarray) -> np.ndarray:
    """Posterior ``p(S_t | z^t)`` (eq. 1), shape like ``prior``, sums to 1."""
    post = np.asarray(prior, dtype=np.float64) * np.asarray(lik, dtype=np.float64)
    total = post.sum()
    return post / total if total > 0 else np.full(len(post), 1.0 / len(post))


def local_integral(place_posterior: np.ndarray, floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Peaks of the locally integrated posterior over places (sec. 3.3).

    Parameters
    ----------
    place_posterior : ndarray, shape (M,)
        Posterior of the places (without "no loop").
    floor : float
        A run is a maximal stretch of places whose posterior exceeds this.

    Returns
    -------
    peaks : ndarray, shape (R,), int
        Most probable place of each run, runs in order of decreasing mass.
    masses : ndarray, shape (R,)
        Total posterior of each run.
    """
    p = np.asarray(place_posterior, dtype=np.float64)
    above = p > floor
    if not above.any():
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    edges = np.diff(np.r_[0, above.astype(np.int8), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    masses = np.array([p[a:b].sum() for a, b in zip(starts, ends, strict=True)])
    peaks = np.array([a + int(np.argmax(p[a:b])) for a, b in zip(starts, ends, strict=True)], dtype=np.int64)
    order = np.argsort(-masses, kind="stable")
    return peaks[order], masses[order]
