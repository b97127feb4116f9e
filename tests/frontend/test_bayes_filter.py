"""Angeli's Bayes filter over places, as pure functions (frontend.methods.bayes_filter)."""

import numpy as np
import pytest

from loopgraph.frontend.methods.bayes_filter import (
    bayes_update,
    gaussian_kernel,
    likelihood,
    local_integral,
    time_evolution,
)


def test_time_evolution_keeps_mass_and_spreads_to_neighbours():
    kernel = gaussian_kernel(1.0)
    assert kernel.sum() == pytest.approx(1.0) and len(kernel) == 7
    post = np.zeros(21)
    post[0], post[11] = 0.5, 0.5  # half on "no loop", half on place 10
    prior = time_evolution(post, 22, kernel)  # two new places join
    assert prior.sum() == pytest.approx(1.0) and len(prior) == 23
    assert prior[0] == pytest.approx(0.9 * 0.5 + 0.1 * 0.5)
    assert np.argmax(prior[1:]) == 10 and prior[1 + 9] == pytest.approx(prior[1 + 11])
    assert prior[1 + 20] == pytest.approx(0.1 * 0.5 / 22)  # far places: only the uniform share


def test_likelihood_is_flat_when_no_place_stands_out():
    np.testing.assert_array_equal(likelihood(np.full(5, 2.0)), np.ones(6))
    lik = likelihood(np.array([0.0, 0.0, 0.0, 9.0]))
    mu, sd = 9 / 4, np.std([0, 0, 0, 9.0])
    np.testing.assert_allclose(lik, [mu / sd + 1, 1, 1, 1, (9 - sd) / mu])


def test_posterior_sums_to_one_and_a_repeated_place_wins():
    rng = np.random.default_rng(0)
    kernel = gaussian_kernel(2.0)
    post = np.ones(1)
    for step in range(6):
        scores = rng.random(50) * 0.2
        scores[30 + step] = 3.0  # the query revisits place 30, 31, ...
        post = bayes_update(time_evolution(post, 50, kernel), likelihood(scores))
        assert post.sum() == pytest.approx(1.0)
    assert np.argmax(post) == 1 + 35 and post[1 + 33 : 1 + 38].sum() > 2 * post[0] > 0.4
    # without anything standing out, "no loop" takes the mass back
    for _ in range(10):
        post = bayes_update(time_evolution(post, 50, kernel), likelihood(np.full(50, 0.1)))
    assert post[0] > 0.5


def test_local_integral_turns_flat_runs_into_peaks():
    p = np.array([0.0, 0.1, 0.3, 0.2, 0.0, 0.0, 0.35, 0.0, 0.05])
    peaks, masses = local_integral(p, 0.01)
    np.testing.assert_array_equal(peaks, [2, 6, 8])
    np.testing.assert_allclose(masses, [0.6, 0.35, 0.05])
    assert len(local_integral(np.zeros(4), 0.01)[0]) == 0
