"""numba options of the kernels that run per pair and per grain.

``HOT`` = cached, no reference counting, numpy's error model:

* ``_nrt=False``: these functions allocate nothing, and with numba's runtime on every array
  argument passed on, or picked (``law = law_gg if … else law_gw``), costs an atomic increment
  and decrement of its reference count; with two threads on the same arrays those atomics
  bounce one cache line between the cores. Settled pile of 2000 disks, the pair loop: 152 µs
  per step with them, 50–54 µs without (two runs; ``benchmarks/compare.py`` gives the whole
  step).
* ``error_model="numpy"``: a division by zero gives ±inf or nan (which the step's finiteness
  check reports with the grain and step) instead of raising inside a worker thread, and
  the division needs no check and no exception path.

(``_nrt`` is numba's own switch for its runtime; numba's test suite uses it the same way.)

``INNER`` = ``HOT`` for functions that only other kernels call (the pair loop's body, the
list build's helpers, the contact geometry): no CPython wrapper. numba writes one for every
function, unboxing each argument from a Python object; for a function handed the records of
kernels/records.py that is some 50 arrays' worth of unboxing code, compiled on a cold first
call and never run (the cold-compile breakdown is in benchmarks/sittings/2026-12-22-amd-3/).
Such a function can not be called from Python; the kernels that are (``advance``, ``rebuild``,
``all_pair_forces``, ``pair_damping``, the laws) keep ``HOT`` or their own options.
"""

HOT = {"cache": True, "_nrt": False, "error_model": "numpy"}
INNER = dict(HOT, no_cpython_wrapper=True)
