"""How many numba threads a simulation's kernel calls use: measured, not assumed.

Each step of the kernel is a few parallel regions that end in a barrier. On a quiet machine
two threads beat one from a few thousand grains up; below that the fork and join of each
region can cost more than the work it splits. When another process keeps one of the cores
busy, every barrier waits for the thread the operating system has descheduled: two threads
then run 3–25× slower than on a quiet machine, while one thread loses only a little.

Two measurements decide, between kernel calls:

* **free cores** (:class:`CoreMonitor`): every ``window`` seconds of wall time, the CPU time
  the cores this process may run on spent busy (``/proc/stat``) minus this process's own CPU
  time, over the wall time, is the number of cores other processes keep busy (a new value
  must hold for two windows); the thread count never
  exceeds the cores left (at least one). Time slices of a few milliseconds make short timings
  of a contended thread count misleading (it sometimes runs at full speed for a slice), so the
  load of the others is measured directly, over many slices.
* **chunk timings** (:class:`ThreadTuner`): among the counts the free cores allow, each is
  timed for a few kernel calls (seconds per particle-step) and the fastest is kept; tuning is
  repeated after ``reprobe_every`` calls (doubled while the choice holds), at once when the
  chosen count gets ``slowdown`` times slower, and when the free cores change.

The trajectory does not depend on the thread count (forces are summed per grain in list
order, never by a parallel reduction): the tuner changes the speed only, never the result
(tests/test_thread_tuner.py checks runs with 1, 2 and tuned threads bitwise).
"""

import os
import time

import numba

__all__ = ["CoreMonitor", "ThreadTuner", "thread_candidates"]


def thread_candidates(most):
    """1, 2, 4, … below ``most``, and ``most`` itself: the counts worth trying."""
    counts, k = [], 1
    while k < most:
        counts.append(k)
        k *= 2
    counts.append(int(most))
    return counts


class CoreMonitor:
    """Cores kept busy by *other* processes, from ``/proc/stat`` and this process's CPU time.

    ``window``: wall seconds between readings (0: every call reads). ``children``: count the
    CPU time of finished child processes as this process's (a benchmark that runs a peer
    engine as a subprocess). ``others()`` returns the latest estimate [cores] (0.0 where
    ``/proc/stat`` is missing, ``available`` False: then only the timings decide).
    """

    def __init__(self, window=0.5, children=False):
        self.window = float(window)
        self.children = bool(children)  # count finished child processes as this process
        self.cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") \
            else list(range(os.cpu_count() or 1))
        self.cores = len(self.cpus)
        self.tick = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
        self.estimate = 0.0
        self.last = self._read()

    def _read(self):
        """(wall [s], busy CPU time of this process's cores [s], own CPU time [s]), or None
        where /proc/stat is missing or unreadable."""
        try:
            with open("/proc/stat") as f:
                lines = [line.split() for line in f if line.startswith("cpu")]
            # only the cores this process may run on (a container's cpuset on a big host)
            rows = {int(r[0][3:]): [int(x) for x in r[1:9]] for r in lines
                    if r[0][3:].isdigit()}
            busy = 0.0
            for cpu in self.cpus:
                j = rows[cpu] + [0] * (8 - len(rows[cpu]))
                busy += sum(j) - j[3] - j[4]  # user … steal, without idle and iowait
        except (OSError, ValueError, IndexError, KeyError):
            return None
        mine = time.process_time()
        if self.children:
            t = os.times()
            mine += t.children_user + t.children_system
        return time.perf_counter(), busy / self.tick, mine

    def others(self):
        """Cores other processes kept busy over the last window [cores]."""
        if self.last is None:
            return 0.0
        now = time.perf_counter()
        if now - self.last[0] < self.window:
            return self.estimate
        reading = self._read()
        if reading is None:  # keep the last estimate
            return self.estimate
        wall, busy, mine = (b - a for a, b in zip(self.last, reading))
        self.last = reading
        if wall > 0:
            self.estimate = max(0.0, (busy - mine) / wall)
        return self.estimate

    @property
    def available(self):
        return self.last is not None

    def free(self):
        """Whole cores left for this process (at least 1)."""
        return max(1, round(self.cores - self.others()))

    def __getstate__(self):  # a checkpoint keeps the settings, not a stale reading
        return {"window": self.window, "children": self.children}

    def __setstate__(self, state):
        self.__init__(state["window"], state.get("children", False))


class ThreadTuner:
    """Choose the numba thread count of each kernel call (see the module docstring).

    ``threads``: ``"auto"`` (tune over :func:`thread_candidates` of numba's thread count when
    the tuner is made) or a whole number ≥ 1 (always that many).
    ``probe_calls``: kernel calls timed per candidate; a candidate more than twice as slow as
    the best finished one is dropped after one call. ``reprobe_every``: calls between
    tunings, doubled (up to ``reprobe_max``) while the choice holds, reset when it changes.
    ``slowdown``: tune again when the median of the last three calls costs this many times
    what the choice cost.
    """

    def __init__(self, threads="auto", probe_calls=3, reprobe_every=50, reprobe_max=1600,
                 slowdown=1.6, monitor=None):
        self.request = threads
        if threads == "auto":
            self.candidates = thread_candidates(numba.get_num_threads())
        else:
            self.candidates = [min(int(threads), numba.config.NUMBA_NUM_THREADS)]
        self.monitor = None if self.fixed else (monitor or CoreMonitor())
        self.probe_calls = int(probe_calls)
        self.reprobe_first = self.reprobe_every = int(reprobe_every)
        self.reprobe_max = int(reprobe_max)
        self.slowdown = float(slowdown)
        self.cap = self.pending_cap = self.candidates[-1]
        self.current = self.candidates[-1]
        self.ascending = False  # the order of the next tuning (flipped each time)
        self.chosen_cost = None  # seconds per particle-step when the count was chosen
        self.recent = []  # costs of the last calls with the chosen count
        self.since_choice = 0
        self.tunings = 0  # finished tunings so far (for reports and tests)
        self._start_probe()

    @property
    def fixed(self):
        return len(self.candidates) == 1

    def _allowed(self):
        return [c for c in self.candidates if c <= self.cap] or [1]

    def _start_probe(self):
        allowed = self._allowed()
        self.probing = len(allowed) > 1
        # alternate the order: while the cost per step drifts (a pile forming), the count
        # timed last would look worse every time
        self.ascending = not self.ascending
        self.queue = list(allowed) if self.ascending else list(reversed(allowed))
        self.probe_costs = {c: [] for c in allowed}
        self.previous = self.current
        self.current = self.queue[0] if self.probing else allowed[0]
        self.recent, self.since_choice = [], 0
        if not self.probing:
            self.chosen_cost = None

    def use(self):
        """Set numba's thread count for the next kernel call; returns the count before."""
        if self.monitor is not None:
            cap = min(self.candidates[-1], self.monitor.free())
            # a new cap must be seen twice in a row (two windows): a load near half a core
            # would otherwise flip it, and restart the tuning, call after call
            if cap != self.cap and cap == self.pending_cap:
                self.cap = cap
                self._start_probe()
            self.pending_cap = cap
        before = numba.get_num_threads()
        if before != self.current:
            numba.set_num_threads(self.current)
        return before

    @staticmethod
    def _median(values):
        return sorted(values)[len(values) // 2]

    def record(self, seconds, particle_steps):
        """Report a kernel call: its wall time [s] and particle-steps."""
        if particle_steps <= 0 or seconds <= 0 or self.fixed:
            return
        cost = seconds / particle_steps
        if self.probing:
            self._probe(cost)
            return
        if self.chosen_cost is None:  # only one count allowed: nothing to compare
            return
        self.since_choice += 1
        self.recent = (self.recent + [cost])[-3:]
        if (self.since_choice >= self.reprobe_every
                or (len(self.recent) == 3
                    and self._median(self.recent) > self.slowdown * self.chosen_cost)):
            self._start_probe()

    def _probe(self, cost):
        costs = self.probe_costs[self.current]
        costs.append(cost)
        finished = [self._median(v) for c, v in self.probe_costs.items()
                    if len(v) >= self.probe_calls and c != self.current]
        if self.chosen_cost is not None and self.current != self.previous:
            finished.append(self.chosen_cost)  # what the count in use cost last time
        hopeless = bool(finished) and cost > 2.0 * min(finished)
        if len(costs) < self.probe_calls and not hopeless:
            return
        self.queue.pop(0)
        if self.queue:
            self.current = self.queue[0]
            return
        medians = {c: self._median(v) for c, v in self.probe_costs.items() if v}
        best = min(medians, key=medians.get)
        self.reprobe_every = (min(2 * self.reprobe_every, self.reprobe_max)
                              if best == self.previous else self.reprobe_first)
        self.current, self.chosen_cost = best, medians[best]
        self.probing, self.recent, self.since_choice = False, [], 0
        self.tunings += 1

    def __getstate__(self):
        # a checkpoint keeps the rule, not this machine's timings: a run continued elsewhere
        # (another machine, a dask worker held to one thread) tunes afresh
        return {"request": self.request}

    def __setstate__(self, state):
        self.__init__(state["request"])

    def describe(self):
        """For reports: the rule and the count in use."""
        if self.fixed:
            return f"{self.current} (fixed)"
        return f"{self.current} (tuned over {self.candidates}, call by call)"
