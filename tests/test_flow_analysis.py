"""Steady flow rate and the Beverloo fit against synthetic data with known answers."""

import numpy as np
import pytest

from spheropoly.analysis.flow import fit_beverloo, mser_truncation, steady_flow


def _exits_with_startup(rng, rate, ramp, duration):
    """Poisson exits whose rate ramps linearly from 0 to ``rate`` over ``ramp`` [time], then
    stays (thinning of a rate-``rate`` process)."""
    t = np.cumsum(rng.exponential(1 / rate, size=int(3 * rate * duration) + 100))
    t = t[t < duration]
    keep = rng.uniform(size=len(t)) < np.clip(t / ramp, 0, 1)
    return t[keep]


def test_steady_flow_cuts_the_startup_and_its_error_means_what_it_says():
    rng = np.random.default_rng(5)
    z, cuts = [], []
    for _ in range(300):
        q = steady_flow(_exits_with_startup(rng, 20.0, ramp=3.0, duration=40.0))
        z.append((q.rate - 20.0) / q.error)
        cuts.append(q.cut)
    z = np.array(z)
    # a fixed 10 % trim would keep part of the ramp (3 time units of 40) and bias Q low by
    # ~2 %; MSER cuts it: no bias beyond a fifth of the error, and the error calibrated
    assert abs(z.mean()) < 0.25
    assert 0.8 < z.std() < 1.25
    assert 1.5 < np.median(cuts) < 4.5  # the cut lands at the end of the ramp


def test_mser_finds_a_level_shift():
    rng = np.random.default_rng(6)
    x = np.concatenate([rng.normal(5.0, 0.5, 200), rng.normal(1.0, 0.5, 1000)])
    assert 190 <= mser_truncation(x) <= 215
    assert mser_truncation(rng.normal(1.0, 0.5, 1000)) < 100  # stationary: little is cut


def test_beverloo_fit_recovers_its_parameters():
    rng = np.random.default_rng(7)
    D = np.array([4.0, 5.0, 6.0, 8.0, 10.0, 12.0])
    truth = 1.1 * (D - 1.4) ** 1.5
    err = 0.02 * truth
    pulls_n, pulls_k = [], []
    for _ in range(200):
        q = truth + rng.normal(0, err)
        fixed = fit_beverloo(D, q, err)
        free = fit_beverloo(D, q, err, free_exponent=True)
        pulls_k.append((fixed["k"] - 1.4) / fixed["k_error"])
        pulls_n.append((free["n"] - 1.5) / free["n_error"])
        assert fixed["dof"] == 4 and free["dof"] == 3
    assert abs(np.mean(pulls_k)) < 0.25 and 0.8 < np.std(pulls_k) < 1.25
    assert abs(np.mean(pulls_n)) < 0.3 and 0.75 < np.std(pulls_n) < 1.3
    # p-values of a right model are uniform: about a tenth below 0.1
    p = [fit_beverloo(D, truth + rng.normal(0, err), err)["p_value"] for _ in range(300)]
    assert 0.05 < np.mean(np.array(p) < 0.1) < 0.16


def test_beverloo_fit_needs_enough_outlets():
    with pytest.raises(ValueError, match="need at least 4 outlets"):
        fit_beverloo([4, 5, 6], [1, 2, 3], [0.1] * 3, free_exponent=True)


def test_periods_flow_rate_cuts_the_first_period_and_pools_the_rest():
    from spheropoly.analysis.clogging import pooled_flow_rate
    from spheropoly.analysis.flow import periods_flow_rate

    rng = np.random.default_rng(7)
    ramp = np.cumsum(np.linspace(2.0, 0.2, 30))  # a start-up: exits ever closer
    first = np.concatenate([ramp, ramp[-1] + np.cumsum(rng.exponential(0.2, 300))])
    one = periods_flow_rate([first])
    alone = steady_flow(first)
    assert (one["rate"], one["error"], one["cut"]) == (alone.rate, alone.error, alone.cut)
    assert one["cut"] > ramp[5]  # the ramp is cut
    second = 100.0 + np.cumsum(rng.exponential(0.2, 200))
    both = periods_flow_rate([first, second])
    kept = first[first >= alone.cut]
    rate, err, used = pooled_flow_rate([len(kept), len(second)],
                                       [kept[-1] - kept[0], second[-1] - second[0]])
    assert (both["rate"], both["error"], both["periods"]) == (rate, err, used) and used == 2
    assert both["rate"] == pytest.approx(5.0, rel=0.15)  # exits every 0.2 time units
