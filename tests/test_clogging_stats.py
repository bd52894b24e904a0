"""Clogging statistics against synthetic data with a known answer (spheropoly.analysis)."""

import math

import numpy as np
import pytest

from spheropoly.analysis import clogging as C


def _geometric(rng, mean, n):
    """Avalanche sizes on {1, 2, …} with P(S ≥ s) = q^(s−1), ⟨s⟩ = 1/(1 − q)."""
    return rng.geometric(1.0 / mean, n)


def test_mean_avalanche_and_its_error_are_right():
    # over 200 campaigns of 60 clogs the pull (⟨s⟩ − μ)/SE must be a unit normal: its mean
    # within 0.2 of 0 and its spread within 15 % of 1 (sampling scatter at n = 200: 0.07, 5 %)
    rng = np.random.default_rng(1)
    pulls = []
    for _ in range(200):
        mean, err, n = C.mean_avalanche(_geometric(rng, 40.0, 60))
        pulls.append((mean - 40.0) / err)
    assert n == 60
    assert abs(np.mean(pulls)) < 0.2
    assert np.std(pulls) == pytest.approx(1.0, abs=0.15)


def test_wilson_interval_covers_the_truth_95_percent_of_the_time():
    rng = np.random.default_rng(2)
    for p, n in ((0.3, 50), (0.05, 40), (0.9, 20)):
        hits = 0
        for _ in range(2000):
            low, high = C.wilson_interval(int(rng.binomial(n, p)), n)
            hits += low <= p <= high
        assert 0.92 < hits / 2000 < 0.985, (p, n, hits)  # Wilson: close to nominal


def test_jamming_probability_of_geometric_avalanches():
    rng = np.random.default_rng(3)
    q = 1 - 1 / 30.0
    sizes = _geometric(rng, 30.0, 400)
    for n_grains in (10, 30, 100):
        j = C.jamming_probability(sizes, n_grains)
        truth = 1 - q ** (n_grains - 1)
        assert j["low"] <= truth <= j["high"]
        assert j["clogs"] == 400 and j["J"] == pytest.approx((sizes < n_grains).mean())


def test_exponential_tail_rate_and_error():
    # geometric sizes have an exact exponential tail, λ = −ln q; pulls must be unit normal
    rng = np.random.default_rng(4)
    mean = 50.0
    rate = -math.log(1 - 1 / mean)
    pulls = []
    for _ in range(200):
        fitted, err, _ = C.exponential_tail(_geometric(rng, mean, 200), s_min=20)
        pulls.append((fitted - rate) / err)
    assert abs(np.mean(pulls)) < 0.25
    assert np.std(pulls) == pytest.approx(1.0, abs=0.15)


def test_ccdf_is_the_fraction_at_or_above():
    s, p = C.avalanche_ccdf([3, 1, 4, 1, 5])
    assert s.tolist() == [1, 3, 4, 5]
    assert p == pytest.approx([1.0, 0.6, 0.4, 0.2])


def test_thomas_durian_fit_recovers_its_parameters():
    rng = np.random.default_rng(5)
    d = np.array([2.0, 2.5, 3.0, 3.5, 4.0])
    a, b = 1.0, 0.35
    truth = np.exp(a + b * d ** 2)
    errors = 0.08 * truth
    pulls = {"a": [], "b": []}
    for _ in range(200):
        noisy = truth + rng.normal(0, errors)
        fit = C.fit_mean_avalanche(d, noisy, errors)
        for name, value in (("a", a), ("b", b)):
            pulls[name].append((fit["params"][name] - value) / fit["errors"][name])
    for name, values in pulls.items():  # unbiased up to a small ln bias, honest errors
        assert abs(np.mean(values)) < 0.3
        assert np.std(values) == pytest.approx(1.0, abs=0.2)
    assert fit["dof"] == 3


def test_power_law_fit_recovers_the_critical_outlet():
    d = np.array([2.0, 2.5, 3.0, 3.5, 4.0, 4.5])
    truth = 5.0 * (6.0 - d) ** -2.0
    fit = C.fit_mean_avalanche(d, truth, 0.01 * truth, model="power")
    assert fit["params"]["D_c"] == pytest.approx(6.0, rel=1e-4)
    assert fit["params"]["gamma"] == pytest.approx(2.0, rel=1e-4)
    assert fit["chi2"] < 1e-6
    with pytest.raises(ValueError, match="unknown model"):
        C.fit_mean_avalanche(d, truth, truth, model="cubic")


def test_pooled_flow_rate_recovers_a_poisson_rate_and_its_error():
    """Avalanches of Poisson exits at rate 7 per time unit, geometric sizes: the pooled rate
    is unbiased and its standard error has the spread it claims (z-scores of 400 studies)."""
    rng = np.random.default_rng(11)
    z = []
    for _ in range(400):
        sizes = rng.geometric(1 / 40, size=30)
        durations = np.array([rng.exponential(1 / 7.0, size=max(s - 1, 0)).sum()
                              for s in sizes])
        q, err, k = C.pooled_flow_rate(sizes, durations)
        assert k == int((sizes >= 2).sum())
        z.append((q - 7.0) / err)
    z = np.array(z)
    assert abs(z.mean()) < 0.2  # unbiased to 0.2 of its error
    assert 0.85 < z.std() < 1.15  # the error means what it says


def test_pooled_flow_rate_weighs_avalanches_by_their_length():
    # a 3-grain avalanche in 1 time unit and a 301-grain one in 100: rate 302/101, not the
    # mean of 2 and 3
    q, err, k = C.pooled_flow_rate([3, 301], [1.0, 100.0])
    assert q == pytest.approx(302 / 101) and k == 2
    assert np.isnan(C.pooled_flow_rate([1, 5], [0.0, 2.0])[1])  # one usable avalanche: no error
