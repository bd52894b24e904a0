"""The thread tuner (spheropoly/thread_tuner.py): it changes the speed, never the trajectory,
and it follows the measured costs and the free cores."""

import numba
import numpy as np
import pytest

from spheropoly import ContactModel, Simulation
from spheropoly.errors import ConfigError
from spheropoly.shapes import regular_polygon
from spheropoly.thread_tuner import ThreadTuner, thread_candidates
from kernel_state import kernel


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
            sim.serial_twins = False  # a small scene: tuned, not the serial twins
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
        assert np.array_equal(kernel(a).f_spring[:kernel(a).counts[1]], kernel(b).f_spring[:kernel(b).counts[1]]), threads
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


def test_the_core_monitor_reads_this_machine(monkeypatch):
    import os

    from spheropoly.thread_tuner import CoreMonitor, usable_cores

    # the caps the environment sets (NUMBA_NUM_THREADS=1 in a test run) would hide a monitor
    # that ignores usable_cores(): read the machine's own limits (affinity, quota)
    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    monkeypatch.delenv("SLURM_CPUS_PER_TASK", raising=False)
    monitor = CoreMonitor(window=0.0)
    # this machine's /proc/stat lists the CPUs of the affinity under their own numbers
    assert monitor.available and monitor.problem is None
    assert monitor.rows == sorted(os.sched_getaffinity(0))
    assert monitor.cores == usable_cores()[0]


def _stat(path, busy_ticks, cpus):
    """A /proc/stat with ``busy_ticks`` of user time on each of ``cpus`` (and idle time)."""
    lines = ["cpu  1 0 0 1 0 0 0 0 0 0"]
    lines += [f"cpu{c} {busy_ticks} 0 0 100000 0 0 0 0 0 0" for c in cpus]
    path.write_text("\n".join(lines + ["intr 0", "ctxt 0"]) + "\n")


def test_the_core_monitor_counts_the_others_from_the_file_and_caps_at_the_quota(tmp_path):
    import os

    from spheropoly.thread_tuner import CoreMonitor

    cpus = sorted(os.sched_getaffinity(0))
    stat = tmp_path / "stat"
    _stat(stat, 0, cpus)
    monitor = CoreMonitor(window=0.0, stat_path=str(stat), limit=len(cpus))
    assert monitor.available and monitor.problem is None
    # (free() takes a reading: window 0)
    _stat(stat, 0, cpus)  # nobody else busy: every core of the affinity is free
    assert monitor.free() == len(cpus) and monitor.estimate == 0.0
    _stat(stat, 10 ** 7, cpus)  # every core busy for far longer than the wall time: one left
    assert monitor.free() == 1 and monitor.estimate > len(cpus)
    quota = CoreMonitor(window=0.0, stat_path=str(stat), limit=1)  # a quota of one core
    assert quota.free() == 1 and quota.estimate == 0.0  # idle, and still one


def test_a_proc_stat_that_does_not_list_this_processs_cpus_is_reported(tmp_path):
    import os

    from spheropoly.thread_tuner import CoreMonitor, ThreadTuner

    cpus = sorted(os.sched_getaffinity(0))
    stat = tmp_path / "stat"
    _stat(stat, 0, [c + 100 for c in cpus])  # as many CPUs, other numbers: renumbered
    renumbered = CoreMonitor(window=0.0, stat_path=str(stat))
    assert renumbered.available and "renumbered" in renumbered.problem
    assert renumbered.rows == [c + 100 for c in cpus]
    _stat(stat, 0, [max(cpus) + 100 + k for k in range(len(cpus) + 1)])  # one CPU more:
    # neither these CPUs nor a renumbering of them — the load of the others is unknown
    lost = CoreMonitor(window=0.0, stat_path=str(stat))
    assert not lost.available and lost.others() == 0.0
    assert "the load of other processes is not known" in lost.problem
    tuner = ThreadTuner("auto", monitor=lost)
    if not tuner.fixed:
        assert "core monitor: " in tuner.describe()
    missing = CoreMonitor(window=0.0, stat_path=str(tmp_path / "none"))
    assert not missing.available and "unreadable" in missing.problem


def _cgroup(tmp_path, proc_lines, files):
    tmp_path.mkdir(parents=True, exist_ok=True)
    proc = tmp_path / "cgroup"
    proc.write_text("\n".join(proc_lines) + "\n")
    root = tmp_path / "fs"
    for rel, text in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    return str(proc), str(root)


def test_cgroup_quotas_v1_and_v2_are_read_the_smallest_on_the_path(tmp_path):
    from spheropoly.thread_tuner import cgroup_cpu_limit

    # v2: the job's limit on a parent of the step's group, the step itself unlimited
    proc, root = _cgroup(tmp_path / "a", ["0::/job/step"],
                         {"job/cpu.max": "250000 100000\n", "job/step/cpu.max": "max 100000\n",
                          "cpu.max": "max 100000\n"})
    assert cgroup_cpu_limit(proc, root) == pytest.approx(2.5)
    # v1: cpu and cpuacct mounted together, a 4-core quota on the group
    proc, root = _cgroup(tmp_path / "b", ["5:memory:/x", "4:cpu,cpuacct:/slurm/job7"],
                         {"cpu,cpuacct/slurm/job7/cpu.cfs_quota_us": "400000\n",
                          "cpu,cpuacct/slurm/job7/cpu.cfs_period_us": "100000\n",
                          "cpu,cpuacct/cpu.cfs_quota_us": "-1\n",
                          "cpu,cpuacct/cpu.cfs_period_us": "100000\n"})
    assert cgroup_cpu_limit(proc, root) == pytest.approx(4.0)
    proc, root = _cgroup(tmp_path / "c", ["1:cpu:/"], {"cpu/cpu.cfs_quota_us": "-1\n",
                                                       "cpu/cpu.cfs_period_us": "100000\n"})
    assert cgroup_cpu_limit(proc, root) is None  # no quota
    assert cgroup_cpu_limit(str(tmp_path / "nothing"), root) is None


def test_usable_cores_is_the_smallest_limit_and_says_which(tmp_path):
    import os

    from spheropoly.thread_tuner import usable_cores

    affinity = len(os.sched_getaffinity(0))
    proc, root = _cgroup(tmp_path, ["0::/"], {"cpu.max": "150000 100000\n"})
    count, seen = usable_cores({}, proc, root)
    assert seen["cgroup_quota"] == pytest.approx(1.5)
    assert count == 1 and seen["limited_by"] == ("cgroup_quota" if affinity > 1 else "affinity")
    count, seen = usable_cores({"SLURM_CPUS_PER_TASK": "1", "NUMBA_NUM_THREADS": "64"},
                               str(tmp_path / "none"), root)
    assert count == 1 and seen["slurm_cpus_per_task"] == 1 and seen["numba_num_threads"] == 64
    assert seen["limited_by"] == ("slurm_cpus_per_task" if affinity > 1 else "affinity")
    count, seen = usable_cores({"SLURM_CPUS_PER_TASK": "lots"}, str(tmp_path / "none"), root)
    assert count == affinity and seen["slurm_cpus_per_task"] is None


def test_tuned_threads_never_exceed_the_usable_cores(monkeypatch):
    import spheropoly.thread_tuner as tt

    monkeypatch.setattr(tt, "usable_cores", lambda *a, **k: (1, {"affinity": 1}))
    tuner = tt.ThreadTuner("auto")
    assert tuner.candidates == [1] and tuner.fixed
    assert tt.ThreadTuner(2).candidates == [min(2, numba.config.NUMBA_NUM_THREADS)]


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
