"""Discharge analysis from exit times: flow rate, clogs and avalanches.

Exit times t_1 ≤ t_2 ≤ … [time since the gate opened] are all the data needed:

* discharge curve N(t), the number of grains out by time t;
* flow rate Q [grains/time] in the steady regime: for a silo that empties, only the exits
  while at least 30 % of the grains remain (the flow slows when the pile gets low); of those,
  the first and last ``trim`` fraction are left out; Q = (n − 1)/(t_last − t_first) over what
  remains, with an uncertainty from the scatter of the rates of ``blocks`` consecutive equal
  blocks (standard error of the mean), which counts the correlated bursts that a Poisson
  estimate would miss;
* clogs: an interval without exits longer than τ is a temporary clog; no exit for T
  (Goldberg et al. 2018 use T = 5 s) or a static arch is a permanent one;
* avalanches: the numbers of grains that leave between consecutive clogs (gaps > τ).
"""

from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["FlowRate", "flow_rate", "clogs", "avalanche_sizes", "discharge_curve"]


@dataclass(frozen=True)
class FlowRate:
    rate: float  # grains/time
    error: float  # standard error, grains/time
    n_exits: int  # exits in the steady window
    window: tuple  # (t_start, t_end) of the steady window [time]

    def as_dict(self):
        return asdict(self)


def discharge_curve(times):
    """(t, N): step curve of the cumulative number of exits."""
    t = np.sort(np.asarray(times, dtype=float))
    return t, np.arange(1, len(t) + 1)


def flow_rate(times, trim=0.1, blocks=8, until=None, last_exit=None):
    """Steady-regime flow rate with a block-scatter uncertainty; NaN if too few exits.

    ``until``: only exits before this time (e.g. before a permanent clog) are used.
    ``last_exit``: only the first ``last_exit`` exits are used — for a silo that empties, the
    flow slows once the pile is low, so the steady window should end while it is still tall.
    """
    t = np.sort(np.asarray(times, dtype=float))
    if until is not None:
        t = t[t <= until]
    if last_exit is not None:
        t = t[:int(last_exit)]
    k = int(trim * len(t))
    steady = t[k:len(t) - k] if len(t) - 2 * k >= 2 else t
    if len(steady) < 2 * blocks or steady[-1] <= steady[0]:
        return FlowRate(float("nan"), float("nan"), len(steady), (float("nan"),) * 2)
    rate = (len(steady) - 1) / (steady[-1] - steady[0])
    edges = np.linspace(0, len(steady) - 1, blocks + 1).round().astype(int)
    block_rates = [(b - a) / (steady[b] - steady[a]) for a, b in zip(edges[:-1], edges[1:])
                   if steady[b] > steady[a]]
    error = float(np.std(block_rates, ddof=1) / np.sqrt(len(block_rates)))
    return FlowRate(float(rate), error, len(steady), (float(steady[0]), float(steady[-1])))


def clogs(times, tau, end_time, permanent_after=5.0):
    """Clog events: list of dicts (start, duration, permanent).

    A gap between consecutive exits (or from the opening, or from the last exit to
    ``end_time``) longer than ``tau`` is a clog; it is permanent if it lasted
    ``permanent_after`` or it is still open at the end of the run.
    """
    t = np.concatenate([[0.0], np.sort(np.asarray(times, dtype=float))])
    out = []
    for a, b in zip(t[:-1], t[1:]):
        if b - a > tau:
            out.append({"start": float(a), "duration": float(b - a),
                        "permanent": bool(b - a >= permanent_after)})
    tail = end_time - t[-1]
    if tail > tau:
        out.append({"start": float(t[-1]), "duration": float(tail),
                    "permanent": bool(tail >= permanent_after), "open_at_end": True})
    return out


def avalanche_sizes(times, tau):
    """Grains per avalanche: runs of exits separated by gaps > τ."""
    t = np.sort(np.asarray(times, dtype=float))
    if len(t) == 0:
        return np.zeros(0, dtype=int)
    breaks = np.flatnonzero(np.diff(t) > tau)
    bounds = np.concatenate([[0], breaks + 1, [len(t)]])
    return np.diff(bounds)
