"""Numba kernels on flat arrays: laws, contact (narrow phase), broadphase, integrate.

Nothing here imports from the layers above or raises; see docs/architecture.md.

Cache guard: numba's on-disk cache (``cache=True``) is keyed on the source file of each cached
function only, but our kernels compile their callees from the other modules into themselves.
After an edit or ``git pull`` that touches only ``laws.py``, a cached ``advance`` would keep the
old law. So on import we hash all kernel sources and drop the cache when the hash changed.
"""

import hashlib
from pathlib import Path


def _guard_numba_cache():
    here = Path(__file__).parent
    digest = hashlib.sha1()
    for source in sorted(here.glob("*.py")):
        digest.update(source.read_bytes())
    cache = here / "__pycache__"
    stamp = cache / "kernel_sources.sha1"
    try:
        if stamp.is_file() and stamp.read_text() == digest.hexdigest():
            return
        cache.mkdir(exist_ok=True)
        for stale in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
            stale.unlink()
        stamp.write_text(digest.hexdigest())
    except OSError:  # read-only install: numba then falls back to its own cache locations
        pass


_guard_numba_cache()
