"""Steady flow rate and the Beverloo fit against synthetic data with known answers."""

import numpy as np
import pytest

from spheropoly.analysis.flow_rate import fit_beverloo, mser_truncation, steady_flow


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
    from spheropoly.analysis.flow_rate import periods_flow_rate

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
    rate, _, used = pooled_flow_rate([len(kept), len(second)],
                                     [kept[-1] - kept[0], second[-1] - second[0]])
    assert both["rate"] == pytest.approx(rate, rel=1e-12) and both["periods"] == used == 2
    assert both["rate"] == pytest.approx(5.0, rel=0.15)  # exits every 0.2 time units


def _ar1_intervals(rng, mean, n, phi, sigma):
    """Intervals between exits μ exp(a_i − σ_a²/2) with a_i a stationary AR(1) series of
    coefficient ``phi`` and variance σ_a² = ``sigma``²: E[interval] = μ exactly, so the true
    rate is 1/μ; bursts of short intervals last ~1/(1 − phi) exits."""
    a = np.empty(n)
    a[0] = rng.normal(0, sigma)
    kicks = rng.normal(0, sigma * np.sqrt(1 - phi ** 2), n)
    for i in range(1, n):
        a[i] = phi * a[i - 1] + kicks[i]
    return mean * np.exp(a - 0.5 * sigma ** 2)


@pytest.mark.parametrize("phi", [0.0, 0.6, 0.9])
def test_blocking_error_of_correlated_exits_has_unit_pulls(phi):
    """The flow-rate error on exits whose intervals are correlated (AR(1)) with a known rate:
    the pulls (Q − Q_true)/δQ have unit spread, where s/√n would be too small by
    √(2 τ_int) (2.0× at phi = 0.6, 4.4× at phi = 0.9)."""
    from spheropoly.analysis.blocking import blocked_mean

    rng = np.random.default_rng(11 + int(10 * phi))
    pulls, naive, taus = [], [], []
    for _ in range(300):
        gaps = _ar1_intervals(rng, 0.05, 4000, phi, 0.5)
        q = steady_flow(np.cumsum(gaps))
        pulls.append((q.rate - 20.0) / q.error)
        naive.append(blocked_mean(gaps).naive_error * q.rate ** 2 / q.error)
        taus.append(q.correlation_time / 0.05)
    pulls = np.array(pulls)
    # Q = 1/ḡ is a little skewed (a short ḡ gives a high Q and a larger δQ): a small bias
    assert abs(pulls.mean()) < 0.25
    assert 0.85 < pulls.std() < 1.25, pulls.std()
    # the integrated correlation time of AR(1) is (1 + phi)/(2 (1 − phi)) in samples for the
    # log-intervals; the intervals' own is close to it
    expected = (1 + phi) / (2 * (1 - phi))
    assert 0.7 * expected < np.median(taus) < 1.3 * expected, (np.median(taus), expected)
    if phi > 0:
        assert np.median(naive) < 0.6  # the naive error is far too small here


def test_blocking_flags_a_series_shorter_than_its_correlation_time():
    from spheropoly.analysis.blocking import blocked_mean

    rng = np.random.default_rng(3)
    slow = _ar1_intervals(rng, 1.0, 400, 0.995, 0.5)  # τ_int ~ 200 samples of 400
    assert not blocked_mean(slow).converged
    assert blocked_mean(rng.normal(size=4000)).converged
    assert np.isnan(blocked_mean([1.0, 2.0]).error)


@pytest.mark.parametrize("law, truth", [
    ("mankoc", {"C": 3.4, "b": 0.35}),
    ("janda", {"C": 3.4, "alpha1": 0.6, "alpha2": 1.5}),
])
def test_exponential_correction_laws_recover_their_parameters(law, truth):
    """Mankoc's and Janda's forms fitted to Q(D) drawn from themselves (2 % errors, outlets
    3–20 d): unbiased parameters with calibrated errors. The exponential correction and
    Beverloo's annulus are nearly the same function: the 3/2 law with k ≈ 0.6 d describes
    the exact points within their 2 % errors (χ² < dof), and a free exponent stays at 3/2 —
    so n > 3/2 in a measurement is not explained by these corrections."""
    from spheropoly.analysis.flow_laws import fit_flow_law, flow_law_value

    rng = np.random.default_rng(17)
    D = np.array([3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 16.0, 20.0])
    exact = flow_law_value({"law": law, "diameter": 1.0, "n": 1.5, **truth}, D)
    err = 0.02 * exact
    pulls = {name: [] for name in truth}
    for _ in range(150):
        fit = fit_flow_law(D, exact + rng.normal(0, err), err, law)
        for name, value in truth.items():
            pulls[name].append((fit[name] - value) / fit[f"{name}_error"])
    for name, p in pulls.items():
        assert abs(np.mean(p)) < 0.3 and 0.75 < np.std(p) < 1.3, (name, np.mean(p), np.std(p))
    beverloo = fit_flow_law(D, exact, err, "beverloo")
    free = fit_flow_law(D, exact, err, "free")
    assert beverloo["chi2"] < beverloo["dof"] and 0.4 < beverloo["k"] < 0.8
    assert abs(free["n"] - 1.5) < 0.05


def test_a_flow_point_without_a_rate_keeps_its_row_and_the_fits_go_on(tmp_path):
    """A point whose runs gave no steady rate (a shape that jams) or all failed is a row with
    its reason; the Beverloo fits and the picture are made from the others."""
    import csv
    import json

    from spheropoly.studies.flow import beverloo_report
    from spheropoly.studies.sweep import _aggregate

    def run(outlet, seed, q, e, status="done"):
        return {"shape": "cow", "outlet": outlet, "seed": seed, "status": status,
                "error": "" if status == "done" else "RuntimeError: boom",
                "flow_rate": q, "flow_rate_error": e, "exits": 100, "mass_flow_rate": q}

    rows = [run(D, s, 3.4 * (D - 1.5) ** 1.5 * (1 + 0.01 * s), 0.5)
            for D in (6.0, 8.0, 10.0, 12.0) for s in (1, 2)]
    rows += [run(4.0, 1, float("nan"), float("nan")), run(4.0, 2, float("nan"), float("nan"))]
    rows += [run(5.0, 1, float("nan"), float("nan"), status="failed")]
    # a point whose reinjection could not keep the head (a fifth of the grains waiting)
    fed = run(14.0, 1, 3.4 * 12.5 ** 1.5 * 0.8, 0.5)
    rows += [{**fed, "reinjection_backlog": 0.2}]
    agg = _aggregate(rows, ["silo.outlet", "grains.shape", "run.seed"], tmp_path, flow=True)
    assert [a["outlet"] for a in agg] == [4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 14.0]
    assert agg[-1]["excluded"] and "feed-limited: 20 %" in agg[-1]["reason"]
    jammed, failed = agg[0], agg[1]
    assert np.isnan(jammed["flow_rate"]) and "jam" in jammed["reason"]
    assert failed["runs"] == 0 and "boom" in failed["reason"]
    table = list(csv.DictReader(open(tmp_path / "aggregate.csv")))
    assert len(table) == 7 and table[0]["reason"]
    fits = beverloo_report(agg, tmp_path)
    assert fits["cow"]["beverloo"]["outlets"] == [6.0, 8.0, 10.0, 12.0]
    assert abs(fits["cow"]["beverloo"]["k"] - 1.5) < 0.3
    assert json.loads((tmp_path / "beverloo.json").read_text())["cow"]["beverloo"]["dof"] == 2
    assert (tmp_path / "beverloo.png").stat().st_size > 10_000


def test_seeds_that_scatter_more_than_their_errors_widen_the_error():
    from spheropoly.studies.flow import aggregate_flow

    def m(q, e):
        return {"flow_rate": q, "flow_rate_error": e, "exits": 10, "mass_flow_rate": q}

    tight = aggregate_flow([m(10.0, 0.1), m(10.1, 0.1), m(9.95, 0.1)])
    assert tight["flow_rate_error"] == pytest.approx(0.1 / np.sqrt(3))  # R < 1: unchanged
    wide = aggregate_flow([m(10.0, 0.1), m(11.0, 0.1), m(9.0, 0.1)])
    assert wide["birge_ratio"] == pytest.approx(10.0)
    assert wide["flow_rate_error"] == pytest.approx(10.0 * 0.1 / np.sqrt(3))
    assert wide["flow_rate_error"] >= wide["seed_scatter_error"] * 0.99


def test_two_flowing_periods_of_correlated_exits_get_an_honest_error():
    """A discharge with one lifted clog: two periods of AR(1)-correlated exits at a known rate.
    The pooled error must have unit pulls — a ratio estimator over two periods can be far too
    small by chance (0.2 % where 2 % was right, in a Beverloo run)."""
    from spheropoly.analysis.flow_rate import periods_flow_rate

    rng = np.random.default_rng(8)
    pulls = []
    for _ in range(200):
        a = np.cumsum(_ar1_intervals(rng, 0.05, 1500, 0.6, 0.5))
        b = a[-1] + 7.0 + np.cumsum(_ar1_intervals(rng, 0.05, 1500, 0.6, 0.5))
        q = periods_flow_rate([a, b])
        pulls.append((q["rate"] - 20.0) / q["error"])
    pulls = np.array(pulls)
    assert abs(pulls.mean()) < 0.25 and 0.85 < pulls.std() < 1.25, (pulls.mean(), pulls.std())
