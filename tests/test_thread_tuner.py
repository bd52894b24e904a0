"""The thread tuner (spheropoly/thread_tuner.py): it changes the speed, never the trajectory,
and it follows the measured costs and the free cores."""

import numba
import numpy as np
import pytest

from spheropoly import ContactModel, Simulation
from spheropoly.errors import ConfigError
from spheropoly.shapes import regular_polygon
from spheropoly.thread_tuner import ThreadTuner, thread_candidates


class FakeMonitor:
    def __init__(self, free):
        self.cores = free

    def free(self):
        return self.cores


needs_two = pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2,
                               reason="needs two numba threads")


def _tuner(most=2, monitor=None, **kw):
    tuner = ThreadTuner("auto", monitor=monitor or FakeMonitor(most), **kw)
    tuner.candidates = thread_candidates(most)
    tuner.cap = tuner.pending_cap = most
    tuner.monitor = monitor or FakeMonitor(most)
    tuner.ascending = False
    tuner._start_probe()
    return tuner


def _feed(tuner, cost_of, calls):
    """Run ``calls`` fake kernel calls whose cost per particle-step is ``cost_of(threads)``."""
    used = []
    for _ in range(calls):
        tuner.use()
        used.append(tuner.current)
        tuner.record(cost_of(tuner.current) * 1000, 1000)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    return used


def test_candidates():
    assert thread_candidates(1) == [1]
    assert thread_candidates(2) == [1, 2]
    assert thread_candidates(6) == [1, 2, 4, 6]
    assert thread_candidates(8) == [1, 2, 4, 8]


@needs_two
def test_tuner_keeps_the_faster_count_and_stays_on_it():
    tuner = _tuner()
    used = _feed(tuner, {1: 30e-9, 2: 20e-9}.get, 100)
    assert tuner.current == 2
    assert used[:3] == [1, 1, 1] and used[3:6] == [2, 2, 2]
    # after the first tuning it stays on 2 but for one re-tuning (after 50 calls): ≤ 3 calls on 1
    assert used[6:].count(1) <= 3
    used = _feed(_tuner(), {1: 20e-9, 2: 30e-9}.get, 40)
    assert used[-30:] == [1] * 30


@needs_two
def test_a_hopeless_count_is_dropped_after_one_call():
    tuner = _tuner()
    used = _feed(tuner, {1: 30e-9, 2: 900e-9}.get, 200)  # two threads on a busy machine
    assert used[:4] == [1, 1, 1, 2]
    assert used.count(2) <= 4  # one call per tuning, tunings spaced 50, 100, … calls apart
    assert tuner.current == 1


@needs_two
def test_a_slowdown_starts_a_new_tuning_at_once():
    tuner = _tuner()
    _feed(tuner, {1: 30e-9, 2: 20e-9}.get, 10)
    assert tuner.current == 2 and not tuner.probing
    _feed(tuner, {1: 30e-9, 2: 400e-9}.get, 3)  # another process takes a core
    assert tuner.probing
    _feed(tuner, {1: 30e-9, 2: 400e-9}.get, 10)
    assert tuner.current == 1


@needs_two
def test_busy_cores_cap_the_count_and_freed_cores_lift_it():
    monitor = FakeMonitor(2)
    tuner = _tuner(monitor=monitor)
    costs = {1: 30e-9, 2: 20e-9}.get
    _feed(tuner, costs, 10)
    assert tuner.current == 2
    monitor.cores = 1
    used = _feed(tuner, costs, 20)
    assert used[1:] == [1] * 19  # capped once two readings agree, whatever the timings say
    monitor.cores = 2
    _feed(tuner, costs, 10)
    assert tuner.current == 2


def test_fixed_count_never_changes():
    tuner = ThreadTuner(1)
    assert tuner.fixed and tuner.monitor is None
    _feed(tuner, {1: 1.0}.get, 5)
    assert tuner.current == 1 and tuner.describe() == "1 (fixed)"


def _hexagon_gas(threads):
    rng = np.random.default_rng(3)
    hexagon = regular_polygon(6, 0.5, 0.05)
    sim = Simulation(ContactModel(normal="spring-dashpot", tangential="cundall-strack",
                                  kn=1e5, restitution=0.7, mu=0.4), gravity=(0.0, -9.81),
                     threads=threads)
    for k in range(150):
        row, col = divmod(k, 15)
        sim.add_grain(hexagon, (1.2 * col + 1.0, 1.2 * row + 1.0), angle=rng.uniform(0, 6.3),
                      velocity=rng.normal(0, 1, 2))
    sim.add_wall((0.0, 0.0), (19.0, 0.0))
    sim.add_wall((0.0, 0.0), (0.0, 30.0))
    sim.add_wall((19.0, 0.0), (19.0, 30.0))
    return sim


@needs_two
def test_the_trajectory_does_not_depend_on_the_thread_count():
    runs = {}
    for threads in (1, 2, "auto"):
        sim = _hexagon_gas(threads)
        if threads == "auto":  # switch on every call: the worst case for bitwise equality
            sim.tuner.monitor = FakeMonitor(2)  # whatever else runs on the machine
            sim.tuner.probe_calls, sim.tuner.reprobe_every = 1, 1
            sim.tuner.reprobe_first = sim.tuner.reprobe_max = 1
        sim.chunk = 50
        sim.run(steps=8000)
        runs[threads] = sim
    a = runs[1]
    for threads in (2, "auto"):
        b = runs[threads]
        assert np.array_equal(a.positions, b.positions), threads
        assert np.array_equal(a.velocities, b.velocities), threads
        assert np.array_equal(a.omegas, b.omegas), threads
        assert np.array_equal(a.f_spring[:a.counts[1]], b.f_spring[:b.counts[1]]), threads
    assert a.contact_count() > 100  # the gas has fallen into a pile: springs were compared
    assert runs["auto"].tuner.tunings > 20


def test_bad_thread_count_is_refused():
    with pytest.raises(ConfigError, match=r"Simulation \[threads\]"):
        Simulation(ContactModel(kn=1e5, restitution=0.5), threads=0)


@needs_two
def test_a_pickled_tuner_keeps_its_rule_and_tunes_afresh():
    import pickle

    tuner = _tuner()
    _feed(tuner, {1: 30e-9, 2: 20e-9}.get, 10)
    again = pickle.loads(pickle.dumps(tuner))
    assert again.request == "auto" and again.tunings == 0 and again.probing == (
        numba.get_num_threads() > 1)
    fixed = pickle.loads(pickle.dumps(ThreadTuner(1)))
    assert fixed.fixed and fixed.current == 1


def test_the_core_monitor_reads_this_machine():
    from spheropoly.thread_tuner import CoreMonitor

    monitor = CoreMonitor(window=0.0)
    assert monitor.cores >= 1
    assert monitor.others() >= 0.0
    assert 1 <= monitor.free() <= monitor.cores


def test_an_old_simulation_pickle_gets_a_tuner_and_the_default_dt_factor():
    import pickle

    sim = _hexagon_gas(1)
    state = dict(sim.__dict__)
    del state["tuner"], state["dt_factor"]
    old = Simulation.__new__(Simulation)
    old.__setstate__(state)
    again = pickle.loads(pickle.dumps(old))
    assert again.dt_factor == 1.0 and again.tuner.request == "auto"
    again.run(steps=50)
