"""kernels/tickets.py: blocks of a parallel loop handed out as threads get free. Every block
must be done exactly once per loop, whoever takes it, for any number of workers and blocks,
with runs of unequal cost (the case the scheme is for)."""

import numba
import numpy as np
import pytest

from spheropoly.kernels.tickets import SPACING, reset, take


@numba.njit(parallel=True)
def _loop(done, who, tickets, workers, per_run, cost, out):
    reset(tickets, workers)
    for w in numba.prange(workers):
        acc = 0.0
        for r in range(workers):
            run = w + r if w + r < workers else w + r - workers
            while True:
                b = take(tickets, run, per_run)
                if b < 0:
                    break
                block = run * per_run + b
                done[block] += 1
                who[block] = w
                for k in range(cost[block]):  # some work, unequal between the runs
                    acc += np.sqrt(k + 1.0)
        out[w] = acc


@pytest.mark.parametrize("workers, per_run", [(1, 5), (2, 1), (2, 16), (3, 7), (4, 33)])
def test_every_block_is_done_exactly_once(workers, per_run):
    threads = min(workers, numba.config.NUMBA_NUM_THREADS)
    numba.set_num_threads(threads)
    try:
        tickets = np.zeros(SPACING * workers, dtype=np.int64)
        blocks = workers * per_run
        rng = np.random.default_rng(workers * 100 + per_run)
        calls = 50
        done = np.zeros(blocks, dtype=np.int64)
        who = np.full(blocks, -1, dtype=np.int64)
        for _ in range(calls):
            # the first run far heavier than the others: its worker falls behind
            cost = rng.integers(10, 200, blocks)
            cost[:per_run] *= 50
            _loop(done, who, tickets, workers, per_run, cost, np.zeros(workers))
        assert (done == calls).all(), done
        assert ((who >= 0) & (who < workers)).all()
        # the counters ran past their runs' ends: every block was taken, none twice
        counters = tickets[::SPACING]
        assert (counters >= per_run).all() and (counters <= per_run + workers).all()
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
