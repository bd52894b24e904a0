"""Steady flow rate of a silo at constant head, and the Beverloo law.

Steady flow rate (``steady_flow``): from the exit times t_1 ≤ … ≤ t_n of a silo whose grains are
reinjected (constant head),

* the start-up transient is detected and cut with MSER-5 (White, Simulation 69 (1997) 323;
  Hoad, Robinson & Davies, JORS 61 (2010) 1389): the intervals between exits are averaged in
  batches of 5, and the truncation point d is the one that minimises the squared standard
  error of the mean of what remains, Σ_{i>d}(x_i − x̄_d)²/(n − d)², searched over the first half;
* Q = (m − 1)/(t_last − t_first) = 1/ḡ over the m exits kept [grains/time], where ḡ is the
  mean interval between exits; its error from the blocking error of ḡ (Flyvbjerg–Petersen,
  spheropoly.analysis.blocking), δQ = Q² δḡ. Blocking finds the correlation time of the
  intervals (bursts, the arch breaking and re-forming) instead of assuming it, and reports
  whether the run was long enough for it (``converged``); the correlation time in time units
  is τ_int ḡ. ``tests/test_flow_analysis.py`` checks the error on AR(1)-correlated intervals
  with a known rate: pulls of unit spread. The older batch-means error (``blocks`` equal
  batches) is kept beside it as ``batch_error``.

The laws of Q(D) (Beverloo with a fixed or free exponent, Mankoc's and Janda's forms) and
their fits are in spheropoly.analysis.flow_laws.

Times in the run's unit [time], outlets D and diameters d [length].
"""

import math
from dataclasses import asdict, dataclass

import numpy as np

from .blocking import blocked_mean
from .clogging import pooled_flow_rate
from .flow_laws import fit_beverloo  # noqa: F401 — its home before flow_laws existed

__all__ = ["SteadyFlow", "fit_beverloo", "mser_truncation", "periods_flow_rate", "steady_flow"]


@dataclass(frozen=True)
class SteadyFlow:
    rate: float  # [grains/time]
    error: float  # standard error [grains/time]
    exits: int  # exits in the steady window
    window: tuple  # (t_first, t_last) of the window [time]
    cut: float  # the transient cut: exits before this time are left out [time]
    batch_error: float = float("nan")  # batch-means error (``blocks`` batches) [grains/time]
    correlation_time: float = float("nan")  # τ_int of the intervals × their mean [time]
    converged: bool = False  # the blocking error reached its plateau

    def as_dict(self):
        return asdict(self)


def mser_truncation(x, batch=5, max_fraction=0.5):
    """Index (into ``x``) where the MSER-``batch`` rule cuts the start-up transient."""
    x = np.asarray(x, dtype=float)
    nb = len(x) // batch
    if nb < 4:
        return 0
    y = x[:nb * batch].reshape(nb, batch).mean(axis=1)
    # for each cut d: Σ_{i≥d}(y_i − ȳ_d)² = S2_d − S1_d²/m, with suffix sums S1, S2, m = nb − d
    s1 = np.cumsum(y[::-1])[::-1]
    s2 = np.cumsum((y * y)[::-1])[::-1]
    d = np.arange(int(max_fraction * nb) + 1)
    m = nb - d
    value = (s2[d] - s1[d] ** 2 / m) / m ** 2
    return int(np.argmin(value)) * batch  # the first minimum, as the loop it replaced


def steady_flow(times, blocks=10, until=None):
    """Steady flow rate with the transient cut by MSER-5 (module docstring); NaN if fewer
    than ``4 blocks`` exits remain. ``until``: only exits before this time (a clog)."""
    t = np.sort(np.asarray(times, dtype=float))
    if until is not None:
        t = t[t <= until]
    nan = SteadyFlow(float("nan"), float("nan"), len(t), (float("nan"),) * 2, float("nan"))
    if len(t) < 4 * blocks:
        return nan
    gaps = np.diff(t)
    start = mser_truncation(gaps)
    kept = t[start:]
    if len(kept) < 4 * blocks or kept[-1] <= kept[0]:
        return nan
    rate = (len(kept) - 1) / (kept[-1] - kept[0])
    edges = np.linspace(0, len(kept) - 1, blocks + 1).round().astype(int)
    rates = np.array([(b - a) / (kept[b] - kept[a]) for a, b in zip(edges[:-1], edges[1:])
                      if kept[b] > kept[a]])
    batch_error = float(rates.std(ddof=1) / math.sqrt(len(rates)))
    blocked = blocked_mean(np.diff(kept))
    error = rate ** 2 * blocked.error
    return SteadyFlow(float(rate), float(error), len(kept), (float(kept[0]), float(kept[-1])),
                      float(kept[0]), batch_error, float(blocked.tau_int * blocked.mean),
                      blocked.converged)


def periods_flow_rate(periods):
    """Steady flow rate of flowing periods (each a sorted array of exit times [time]) of one
    discharge whose clogs were lifted: the first period's start-up transient is cut by MSER-5
    (steady_flow); one period — its rate and blocking error; several — Q = Σ(n − 1)/ΣT over
    them, which is 1/ḡ of the intervals within the periods put end to end (the gaps across a
    clog left out), with the blocking error of ḡ; from ten periods on, the ratio-estimator
    error over independent periods (analysis.clogging.pooled_flow_rate) is taken when it is
    larger, and it is the error when there are too few intervals for blocking. (A ratio estimator over two or three periods can be far too small by chance.)
    Returns a dict: rate [grains/time], error, cut [time], correlation_time [time], converged
    and, when pooled, periods (how many were used)."""
    periods = [np.asarray(p, dtype=float) for p in periods]
    first = steady_flow(periods[0]) if periods else steady_flow([])
    if periods and np.isfinite(first.cut):
        periods[0] = periods[0][periods[0] >= first.cut]
    if len(periods) <= 1:
        return {"rate": first.rate, "error": first.error, "cut": first.cut,
                "correlation_time": first.correlation_time, "converged": first.converged}
    gaps = np.concatenate([np.diff(t) for t in periods if len(t) >= 2] or [np.zeros(0)])
    used = sum(len(t) >= 2 for t in periods)
    nan = float("nan")
    if len(gaps) == 0 or gaps.sum() <= 0:
        return {"rate": nan, "error": nan, "cut": first.cut, "periods": used,
                "correlation_time": nan, "converged": False}
    rate = len(gaps) / float(gaps.sum())
    blocked = blocked_mean(gaps)
    error = rate ** 2 * blocked.error
    if used >= 10 or not np.isfinite(error):
        # many independent periods, or too few intervals for blocking (short periods
        # between clogs): the ratio-estimator error over the periods
        _, ratio_error, _ = pooled_flow_rate([len(t) for t in periods],
                                             [t[-1] - t[0] if len(t) else 0.0 for t in periods])
        error = max(error, ratio_error) if np.isfinite(error) else ratio_error
    return {"rate": float(rate), "error": float(error), "cut": first.cut, "periods": used,
            "correlation_time": float(blocked.tau_int * blocked.mean),
            "converged": blocked.converged}
