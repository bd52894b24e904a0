"""Numba kernels on flat arrays: laws, contact (narrow phase), broadphase, integrate.

Nothing here imports from the layers above or raises; see docs/architecture.md.

The compile cache. numba's on-disk cache (``cache=True``) stamps each function's entry with
its own source file only, but our kernels compile their callees from the other modules into
themselves: after an edit or ``git pull`` that touches only ``laws.py``, a cached ``advance``
would keep the old law. So every kernel's entry is stamped with one hash of all the kernel
sources (a cache locator put in front of numba's own): when any kernel source changes, every
entry is stale, and numba compiles and overwrites it in place. Nothing is ever deleted, and
where the cache lives is numba's rule: ``NUMBA_CACHE_DIR`` if set, else the package's
``__pycache__`` if writable, else numba's user-wide cache folder.

Processes on one machine that start together (dask workers, a sweep) take turns at a file
lock around their first kernel call (:func:`first_call_lock`): one compiles, the others then
load what it wrote, instead of all compiling the same kernels at once.
"""

import contextlib
import hashlib
import os
import tempfile
from pathlib import Path

from numba.core import caching, config

_HERE = Path(__file__).resolve().parent


def _sources_digest():
    digest = hashlib.sha256()
    for source in sorted(_HERE.glob("*.py")):
        digest.update(source.name.encode())
        digest.update(source.read_bytes())
    return digest.hexdigest()


#: hash of every kernel source file: the stamp of every kernel's cache entry
KERNEL_SOURCES = _sources_digest()


def _stamped(locator):
    """``locator`` (a numba cache locator class) for kernel functions only, stamped with
    :data:`KERNEL_SOURCES` instead of the function's own file."""

    class KernelSourcesLocator(locator):
        def get_source_stamp(self):
            return ("spheropoly.kernels", KERNEL_SOURCES)

        @classmethod
        def from_function(cls, py_func, py_file):
            try:
                ours = Path(py_file).resolve().parent == _HERE
            except (OSError, TypeError):
                ours = False
            return super().from_function(py_func, py_file) if ours else None

    KernelSourcesLocator.__name__ = f"KernelSources{locator.__name__.lstrip('_')}"
    return KernelSourcesLocator


def _install_locators():
    # numba ≥ 0.64 names these without the leading underscore
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl")
    names = ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator")
    bases = [getattr(caching, n, None) or getattr(caching, "_" + n) for n in names]
    ours = [_stamped(b) for b in bases]
    if not any(c.__name__.startswith("KernelSources") for c in impl._locator_classes):
        impl._locator_classes = ours + list(impl._locator_classes)


_install_locators()


def cache_folder():
    """Where this machine's processes meet for :func:`first_call_lock`: ``NUMBA_CACHE_DIR``
    if set, else the temporary folder (never the package's folder)."""
    return Path(config.CACHE_DIR) if config.CACHE_DIR else Path(tempfile.gettempdir())


@contextlib.contextmanager
def first_call_lock():
    """Hold the machine-wide compile lock (a ``flock`` on a file in :func:`cache_folder`)
    for the duration of the block; without ``fcntl`` or a writable folder, no lock."""
    try:
        import fcntl
    except ImportError:  # not POSIX: numba's own atomic writes still keep the cache valid
        yield
        return
    try:
        folder = cache_folder()
        folder.mkdir(parents=True, exist_ok=True)
        handle = open(folder / f"spheropoly-compile-{os.getuid()}.lock", "a")
    except OSError:
        yield
        return
    with handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
