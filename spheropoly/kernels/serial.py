"""Serial twins of the parallel kernels of the step, for scenes that run on one thread.

``advance`` and ``rebuild`` are numba ``parallel=True`` functions: on one thread their loops
still go through numba's parallel machinery (a scheduler call and a barrier per loop), and
compiling that machinery is most of a cold first call (docs/architecture.md, "How the
kernels are compiled"). The twins here are the same Python functions compiled without
``parallel`` — ``prange`` is then ``range`` — and the twin of ``advance`` calls the twin of
``rebuild``. Same code, same order of every sum: the trajectories are bitwise those of the
parallel kernels on any thread count (tests/test_specialised_paths.py). The simulation picks
them when its calls run on one thread (``Simulation.serial_kernels()``,
spheropoly/simulation/reading.py), so a small scene or a sweep's one-thread worker compiles
only these.

Each twin is a copy of the function object with its own name (so numba's cache keeps its
entries apart from the parallel kernel's) and its own globals, in which the callees are
swapped for their twins; the kernel-source stamp of kernels/__init__.py covers them like the
others.
"""

import numba as nb

from . import broadphase, integrate

__all__ = ["advance", "rebuild"]


def _twin(kernel, name, inner=False, **callees):
    """``kernel``'s Python function compiled without ``parallel``, named ``name``, with the
    globals in ``callees`` swapped (a callee's twin for the callee); ``inner``: called only
    from the twin of ``advance``, so without a CPython wrapper (kernels/options.py, INNER)."""
    py = kernel.py_func
    scope = dict(py.__globals__)
    scope.update(callees)
    # type(py) is Python's function type (the kernels import only math, numba and numpy)
    func = type(py)(py.__code__.replace(co_name=name, co_qualname=name), scope, name,
                    py.__defaults__, py.__closure__)
    func.__qualname__ = name
    func.__module__ = py.__module__
    func.__doc__ = py.__doc__
    options = {k: v for k, v in kernel.targetoptions.items()
               if k not in ("parallel", "nopython")}
    # no reference counting: nothing in the twins allocates, and with numba's runtime on,
    # every array of the records handed from one kernel to another is counted up and down
    # at each call (a fixed cost per step; an inlined helper given arrays in a loop over
    # grains pays it per grain)
    options["_nrt"] = False
    if inner:
        options["no_cpython_wrapper"] = True
    return nb.njit(cache=True, **options)(func)


rebuild = _twin(broadphase.rebuild, "rebuild_serial", inner=True)
# its team is one thread, whose member runs the phases in order without claims
advance = _twin(integrate.advance, "advance_serial", rebuild=rebuild, _member=integrate._solo)
