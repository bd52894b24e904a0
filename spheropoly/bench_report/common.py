"""Constants, sizes and small helpers shared by the sections of the report."""

import contextlib
import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np

from ..errors import SimulationError
from ..simulation import Simulation


#: Section names, in the page's order (``--only`` takes these).
SECTIONS = ("integrators", "stiffness", "vertices", "silo", "scaling", "peers",
            "recommendations", "machine")
#: Sections that run simulations; the others are read or derived at every report.
MEASURED = ("integrators", "stiffness", "vertices", "silo", "scaling")
TITLES = {"integrators": "1. Integrators", "stiffness": "2. Stiffness k_n",
          "vertices": "3. Cow vertex count", "silo": "4. Silo answer against Δt and k_n",
          "scaling": "5. Scaling", "peers": "6. Peers, levers, busy cores, roofline",
          "recommendations": "7. Recommendations",
          "machine": "8. Machine and commands"}
JSON_NAME = "bench_report.json"
INTEGRATORS = ("verlet", "gear5", "euler")
COLOURS = {"verlet": "#1f77b4", "gear5": "#d62728", "euler": "#2ca02c"}
G = 9.81


@dataclass(frozen=True)
class Sizes:
    """How big each measurement is (``FULL`` for the page, ``SMOKE`` for the test)."""

    # 1. integrators: Δt multiples of auto, collision phases, cow gas, trajectory
    factors: tuple = (0.25, 0.5, 1.0, 2.0, 4.0)
    phases: int = 4  # onsets per collision spread over one step (the error depends on it)
    gas_grid: tuple = (6, 5)  # cows in the box: columns × rows
    gas_time: float = 20.0  # [time]
    order_factors: tuple = (0.125, 0.25, 0.5, 1.0, 2.0)
    order_reference: float = 1.0 / 32.0
    order_steps: int = 1000  # trajectory length in steps of Δt_auto
    order_seeds: int = 5
    # 2. stiffness (constant-head silo of disks)
    kns: tuple = (1e4, 3e4, 1e5, 3e5, 1e6)
    flow_grains: int = 250
    flow_time: float = 80.0  # discharge time [time]
    # 3. cow vertex count
    vertex_counts: tuple = (8, 12, 16, 24, 32, 56)
    cow_pile: int = 500
    cow_silo_grains: int = 240
    cow_flow_time: float = 20.0
    # 4. clogging campaigns: (Δt multiple, k_n) points
    campaign_points: tuple = ((0.5, 1e5), (1.0, 1e5), (2.0, 1e5), (1.0, 1e4), (1.0, 3e4),
                              (1.0, 3e5), (1.0, 1e6), (0.5, 1e4), (2.0, 1e4))
    campaign_clogs: int = 10
    campaign_time: float = 300.0  # discharge budget per campaign [time]
    # the same campaign with ClogRules.sleep_after (f, k_n, sleep_after [time]), or None
    sleep_point: tuple | None = (1.0, 1e5, 0.25)
    # 5. scaling
    scaling_n: tuple = (1000, 10000, 100000)
    shape_n: int = 1000
    relax_time: float = 2.0  # most relaxation of a dense pile before timing [time]
    timed_steps: int = 300
    repeats: int = 3
    smoke: bool = False


FULL = Sizes()
# cow_flow_time: steady_flow wants 40 exits after the start-up cut; 3 time units gave ~63
# exits, and a cut of more than 23 then left no rate (a 56-vertex cow, once)
SMOKE = Sizes(factors=(0.25, 0.5, 1.0, 2.0, 4.0), phases=2, gas_grid=(3, 3), gas_time=1.0,
              order_steps=600, order_seeds=3,
              kns=(1e4, 1e5), flow_grains=100, flow_time=4.0,
              vertex_counts=(8, 56), cow_pile=100, cow_silo_grains=100, cow_flow_time=5.0,
              campaign_points=((1.0, 3e4), (2.0, 3e4), (1.0, 1e4)), campaign_clogs=2,
              campaign_time=15.0, sleep_point=None,
              scaling_n=(1000, 4000), shape_n=200, timed_steps=150, repeats=2, smoke=True)


def default_out():
    """The repository's ``docs/`` folder (next to the package)."""
    return Path(__file__).resolve().parents[2] / "docs"


# ---- small helpers ------------------------------------------------------------------------
def _finite(x):
    """``x`` as a float, or None when it is not a finite number."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _clean(obj):
    """A JSON-safe copy: numpy scalars to Python, non-finite floats to None."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _finite(obj)
    return obj


@contextlib.contextmanager
def _numba_threads(count):
    """numba's thread count set to ``count`` inside the block (restored after)."""
    before = numba.get_num_threads()
    numba.set_num_threads(min(count, numba.config.NUMBA_NUM_THREADS))
    try:
        yield
    finally:
        numba.set_num_threads(before)


def one_thread(measure):
    """Run a section's measurement on one numba thread: its scenes hold at most a few hundred
    grains, where a second thread only adds barriers (spheropoly.thread_tuner), and the
    simulations it builds (silos, campaigns) then fix their thread count to 1."""
    @functools.wraps(measure)
    def wrapper(*args, **kwargs):
        with _numba_threads(1):
            return measure(*args, **kwargs)
    return wrapper


def _auto_dt(model, shapes):
    """Δt = auto [time] of a scene holding these shapes (density 1), by the simulation's rule."""
    probe = Simulation(model=model, gravity=(0.0, 0.0), threads=1)
    for k, shape in enumerate(shapes):
        probe.add_grain(shape, (4.0 * k * max(s.bounding_radius for s in shapes), 0.0))
    return probe.ensure_built().dt


def _rate(sim, since=(0.0, 0)):
    """Kernel seconds per particle-step since ``since`` = (kernel_seconds, particle_steps)."""
    ks = sim.timings["kernel_seconds"] - since[0]
    ps = sim.timings["particle_steps"] - since[1]
    return ks / ps if ps else float("nan")


def _mark(sim):
    return sim.timings["kernel_seconds"], sim.timings["particle_steps"]


def _failure(exc):
    """(status, note) of a run that could not go on: refused at build, or unstable."""
    status = "unstable" if isinstance(exc, SimulationError) else "refused"
    return status, str(exc).splitlines()[0][:160]


def _slope(x, y):
    """Least-squares slope of log y against log x over the finite positive points."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(x[ok]), np.log(y[ok]), 1)[0])


class _Ticker:
    """One tqdm bar over every run of the report (or nothing)."""

    def __init__(self, total, enabled):
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="run", dynamic_ncols=True, leave=False)

    def __call__(self, label):
        if self.bar is not None:
            self.bar.set_description(label[:40])
            self.bar.update(1)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _runs(section, sizes):
    """How many runs ``section`` makes at ``sizes`` (for the progress bar)."""
    if section == "integrators":
        per = len(sizes.factors) * 2 + sizes.order_seeds * (len(sizes.order_factors) + 1)
        return len(INTEGRATORS) * per
    if section == "stiffness":
        return len(sizes.kns) + 1
    if section == "vertices":
        return 2 * len(sizes.vertex_counts)
    if section == "silo":
        return len(sizes.campaign_points) + (sizes.sleep_point is not None)
    if section == "scaling":
        return len(sizes.scaling_n) + 2
    return 0
