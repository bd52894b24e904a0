"""The kernels' compile cache: one stamp for all kernel sources, NUMBA_CACHE_DIR respected,
nothing under the package deleted, and concurrent first calls that take turns."""

import os
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

import spheropoly.kernels as kernels
from spheropoly.kernels import broadphase, contact, integrate, laws, serial
from kernel_state import kernel

PACKAGE_KERNELS = Path(kernels.__file__).parent


def _locator(dispatcher):
    return dispatcher._cache._impl.locator


@pytest.mark.parametrize("dispatcher", [integrate.advance, broadphase.rebuild,
                                        contact.pair_forces, laws.tangential_force,
                                        serial.advance, serial.rebuild])
def test_every_kernel_is_stamped_with_all_kernel_sources(dispatcher):
    locator = _locator(dispatcher)
    assert type(locator).__name__.startswith("KernelSources")
    assert locator.get_source_stamp() == ("spheropoly.kernels", kernels.KERNEL_SOURCES)


def test_the_stamp_changes_with_any_kernel_source(tmp_path, monkeypatch):
    for source in PACKAGE_KERNELS.glob("*.py"):
        (tmp_path / source.name).write_bytes(source.read_bytes())
    monkeypatch.setattr(kernels, "_HERE", tmp_path)
    assert kernels._sources_digest() == kernels.KERNEL_SOURCES
    laws_copy = tmp_path / "laws.py"
    laws_copy.write_text(laws_copy.read_text() + "\n# an edit of the laws only\n")
    assert kernels._sources_digest() != kernels.KERNEL_SOURCES


def test_functions_outside_the_kernels_keep_numba_s_own_stamp(tmp_path):
    script = tmp_path / "mine.py"
    script.write_text("def f(x):\n    return x\n")
    ours = type(_locator(integrate.advance))
    assert ours.from_function(lambda x: x, str(script)) is None


def test_numba_cache_dir_is_used_and_nothing_in_the_package_is_deleted(tmp_path):
    # a stale entry from another version of the sources, where the old guard deleted files
    pycache = PACKAGE_KERNELS / "__pycache__"
    pycache.mkdir(exist_ok=True)
    sentinel = pycache / "laws.stale_entry_from_another_version.nbi"
    sentinel.write_bytes(b"not a cache index")
    cache = tmp_path / "cache"
    probe = textwrap.dedent("""
        import numpy as np
        from spheropoly.kernels import laws
        law = np.array([1e5, 0.0, 0.5, 0.5, 0.0, 0.0, 0.0, 0.0])
        laws.damping_coefficient(law, 1.0)
    """)
    try:
        env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
        subprocess.run([sys.executable, "-c", probe], env=env, check=True, timeout=300)
        assert sentinel.exists()
        written = list(cache.rglob("laws.damping_coefficient-*.nbi"))
        assert len(written) == 1, sorted(p.name for p in cache.rglob("*"))
        assert written[0].parent.name.startswith("kernels_")
    finally:
        sentinel.unlink()


def test_first_calls_take_turns(tmp_path, monkeypatch):
    monkeypatch.setattr(kernels.config, "CACHE_DIR", str(tmp_path))
    inside = []
    overlaps = []

    def first_call(k):
        with kernels.first_call_lock():
            inside.append(k)
            if len(inside) > 1:
                overlaps.append(tuple(inside))
            time.sleep(0.05)
            inside.remove(k)

    threads = [threading.Thread(target=first_call, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert overlaps == []
    assert list(tmp_path.glob("spheropoly-compile-*.lock"))


def test_a_checkpoint_passes_the_kernels_the_same_array_types():
    import pickle

    import numba

    import spheropoly as sp

    sim = sp.Simulation(model=sp.ContactModel(kn=1e5, restitution=0.5),
                        gravity=(0.0, 0.0))
    sim.add_grain(sp.shapes.load("cow"), (0.0, 0.0))
    sim.add_grain(sp.shapes.disk(0.5), (3.0, 0.0))
    sim.ensure_built()
    back = pickle.loads(pickle.dumps(sim))
    for name in ("vertices", "offsets", "counts", "radii", "bounding_radii"):
        before = numba.typeof(getattr(kernel(sim).packed, name))
        after = numba.typeof(getattr(kernel(back).packed, name))
        assert before == after, (name, before, after)


FIRST_RUN = textwrap.dedent("""
    import sys
    from numba.core import event
    import spheropoly as sp

    compiled = []

    class Count(event.Listener):
        def on_start(self, ev):
            name = ev.data["dispatcher"].py_func.__module__
            if name.startswith("spheropoly.kernels"):
                compiled.append(name)

        def on_end(self, ev):
            pass

    event.register("numba:compile", Count())
    model = sp.ContactModel(kn=1e5, restitution=0.5, tangential="cundall-strack", mu=0.5)
    sim = sp.Simulation(model=model, gravity=(0.0, -9.81))
    sim.add_wall((-5.0, 0.0), (5.0, 0.0))
    sim.add_grain(sp.shapes.load("cow"), (0.0, 1.0))
    sim.add_grain(sp.shapes.disk(0.5), (2.0, 0.6))
    sim.advance(50)
    print(len(compiled), repr(sim.positions.tolist()))
""")


def test_four_processes_compiling_into_one_empty_cache_all_succeed(tmp_path):
    """Four first runs at once on an empty NUMBA_CACHE_DIR: all finish with the same
    trajectory, and a fifth run afterwards finds every kernel in the cache (compiles none)."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), NUMBA_NUM_THREADS="1")
    runs = [subprocess.Popen([sys.executable, "-c", FIRST_RUN], env=env, text=True,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range(4)]
    outs = [r.communicate(timeout=900) for r in runs]
    assert [r.returncode for r in runs] == [0] * 4, [err[-2000:] for _, err in outs]
    trajectories = {out.split(" ", 1)[1] for out, _ in outs}
    assert len(trajectories) == 1
    compiles = sorted(int(out.split(" ", 1)[0]) for out, _ in outs)
    assert compiles[0] == 0 and compiles[-1] > 0  # one compiled, the others loaded
    fifth = subprocess.run([sys.executable, "-c", FIRST_RUN], env=env, text=True,
                           capture_output=True, timeout=600, check=True)
    assert fifth.stdout.split(" ", 1) == ["0", trajectories.pop()]
