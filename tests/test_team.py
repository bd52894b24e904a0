"""The step loop's team of threads (kernels/team.py): every chunk of every phase runs exactly
once, on any schedule, and the team never waits for a thread that does not run.

Each check runs in a child process with a time limit: a protocol that deadlocks must fail the
test, not hang the suite.
"""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

TIMEOUT = 600  # s; a run takes seconds (most of it compiling)
# the children may run two numba threads on a one-core machine too (the team's arrays are
# sized for NUMBA_NUM_THREADS)
ENV = dict(os.environ, NUMBA_NUM_THREADS="2")

# a synthetic kernel on the team's primitives: phases of random chunk counts, kinds
# alternating by a rule of the finisher's, each chunk spinning for a random time so that the
# threads interleave differently at every phase; counts[phase, chunk] is how often the chunk
# ran, kinds[phase, chunk] the kind the running thread read from the phase's word
PROTOCOL = textwrap.dedent("""
    import json, sys
    import numba as nb
    import numpy as np
    from spheropoly.kernels import team

    @nb.njit
    def member(w, threads, sync, chunk_counts, spins, counts, kinds, sink):
        seen = 0
        while True:
            word = team.wait(sync, seen)
            if word < 0:
                return
            seen = word
            number = team.number_of(word)
            chunks = team.chunks_of(word)
            for i in range(chunks):
                c = team.nth_chunk(w, i, threads, chunks)
                if not team.claim(sync, c, number):
                    continue
                p = number - 1
                counts[p, c] += 1
                kinds[p, c] = team.kind_of(word)
                x = 0.0
                for k in range(spins[p, c]):
                    x += k * 1e-9
                sink[w] += x
                if team.chunk_done(sync):
                    if number == chunk_counts.shape[0]:
                        team.dismiss(sync)
                    else:
                        team.publish(sync, number, number % 2, chunk_counts[number])
                    break

    @nb.njit(parallel=True)
    def run(threads, sync, chunk_counts, spins, counts, kinds, sink):
        team.start(sync, 0, chunk_counts[0])
        for w in nb.prange(threads):
            member(w, threads, sync, chunk_counts, spins, counts, kinds, sink)

    threads, numba_threads, phases, seed = map(int, sys.argv[1:5])
    nb.set_num_threads(numba_threads)
    rng = np.random.default_rng(seed)
    most = team.CHUNKS_PER_WORKER * threads
    chunk_counts = rng.integers(1, most + 1, phases)
    spins = rng.integers(0, 3000, (phases, most))
    counts = np.zeros((phases, most), dtype=np.int64)
    kinds = np.full((phases, most), -1, dtype=np.int64)
    sync = np.zeros(team.sync_size(threads), dtype=np.int64)
    run(threads, sync, chunk_counts, spins, counts, kinds, np.zeros(threads))
    print(json.dumps({"chunk_counts": chunk_counts.tolist(), "counts": counts.tolist(),
                      "kinds": kinds.tolist()}))
""")


def _protocol(threads, numba_threads, phases, seed):
    out = subprocess.run([sys.executable, "-c", PROTOCOL, str(threads), str(numba_threads),
                          str(phases), str(seed)], capture_output=True, text=True,
                         timeout=TIMEOUT, check=True, env=ENV)
    return json.loads(out.stdout)


@pytest.mark.parametrize("threads, numba_threads", [(2, 2), (3, 2), (2, 1)])
def test_every_chunk_of_every_phase_runs_once_with_the_kind_of_its_phase(threads,
                                                                        numba_threads):
    # (3, 2): more members than running threads; (2, 1): numba runs the two members one
    # after the other — the first must do all the work, the second find the team dismissed
    phases = 3000
    got = _protocol(threads, numba_threads, phases, seed=threads * 10 + numba_threads)
    counts = np.array(got["counts"])
    kinds = np.array(got["kinds"])
    chunk_counts = np.array(got["chunk_counts"])
    assert chunk_counts.min() == 1 and chunk_counts.max() == 4 * threads
    ran = np.arange(counts.shape[1])[None, :] < chunk_counts[:, None]
    assert np.all(counts[ran] == 1), "a chunk ran twice or never"
    assert np.all(counts[~ran] == 0), "a chunk beyond its phase's count ran"
    # phase p (counted from 0) was published with kind p % 2 (the first with 0)
    expected = np.broadcast_to((np.arange(phases) % 2)[:, None], kinds.shape)
    assert np.all(kinds[ran] == expected[ran])


# the step loop itself with its two members run one after the other on one thread: numba's
# parallel kernel given a team of two while numba runs one thread
SERIALISED = textwrap.dedent("""
    import hashlib, sys
    import numba
    import numpy as np
    from spheropoly.bench import settle_scene
    from spheropoly.kernels import records as R

    team, numba_threads, serial_twins = map(int, sys.argv[1:4])
    sim = settle_scene("hexagon", n=120, width=30.0, seed=3, threads=numba_threads)
    sim.serial_twins = bool(serial_twins)
    real_run = R.Run  # (this child process only) every call's Run asks for a team of `team`
    R.Run = lambda **kw: real_run(**dict(kw, threads=team))
    sim.run(steps=3000)
    h = hashlib.sha1()
    for a in (sim.positions, sim.angles, sim.velocities, sim.omegas):
        h.update(np.ascontiguousarray(a).tobytes())
    e = sim.energy()
    h.update(np.array([e["kinetic"], e["elastic"], e["dissipated"]]).tobytes())
    print(sim.kernel_choice()["kernels"], "|", h.hexdigest())
""")


def _digest(team, numba_threads, serial_twins):
    out = subprocess.run([sys.executable, "-c", SERIALISED, str(team), str(numba_threads),
                          str(int(serial_twins))], capture_output=True, text=True,
                         timeout=TIMEOUT, check=True, env=ENV)
    return [s.strip() for s in out.stdout.strip().split("|")]


def test_the_step_loop_gives_the_same_trajectory_when_its_members_run_one_by_one():
    kernels_two, two = _digest(team=2, numba_threads=2, serial_twins=False)
    kernels_one, one_by_one = _digest(team=2, numba_threads=1, serial_twins=False)
    kernels_twin, twin = _digest(team=1, numba_threads=1, serial_twins=True)
    assert "serial" not in kernels_two and "serial" not in kernels_one
    assert "serial" in kernels_twin
    assert one_by_one == two == twin
