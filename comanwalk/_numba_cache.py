"""Where numba caches comanwalk's compiled kernels, and when a cached kernel is stale.

numba's own cache files a kernel under a directory named after the absolute path of its
source file and trusts it while that one file is unchanged. Two things follow that do not
suit comanwalk: every clone of the project at another path compiles all the kernels again
(about 15 s per process that first needs them), and a kernel that calls a compiled
function of another file (``sim/kernel.py`` calls ``sim/kernel_math.py`` and the C API
declarations of ``sim/capi.py``) keeps its cached machine code when only that other file
changes, so it would run the old arithmetic.

:class:`KernelCacheLocator` files every cached kernel of the package under
``$NUMBA_CACHE_DIR/kernels-<digest>/<folder>``, the digest a SHA-256 of the contents of
all the files in :data:`KERNEL_SOURCES` together (and of numba's version): a clone
anywhere with the same kernel sources finds the kernels compiled, and a change to any of
those files compiles them all again. The numba index still checks its own version, the
signature and the CPU it was compiled for. Functions outside the package keep numba's
locators. :func:`install` puts the locator first; the kernel modules call it before they
define their functions (numba picks a function's locator when it is decorated).
"""

from __future__ import annotations

import hashlib
import os
from functools import lru_cache
from pathlib import Path

from numba.core import caching, config

PACKAGE = Path(__file__).resolve().parent

#: The package's files whose compiled code is cached, or is called from cached code: a change
#: to any of them makes every cached kernel stale (tests/test_exact.py keeps the list whole).
KERNEL_SOURCES: tuple[str, ...] = (
    "gait/preview_kernels.py",
    "robot/kernels.py",
    "sim/capi.py",
    "sim/kernel.py",
    "sim/kernel_math.py",
)


@lru_cache(maxsize=1)
def kernel_digest() -> str:
    """SHA-256 (hex) over numba's version and the contents of :data:`KERNEL_SOURCES`."""
    import numba

    h = hashlib.sha256(numba.__version__.encode())
    for rel in KERNEL_SOURCES:
        h.update(rel.encode() + b"\0")
        h.update((PACKAGE / rel).read_bytes())
    return h.hexdigest()


class KernelCacheLocator(caching._CacheLocator):
    """numba cache locator for the package's kernels (the module docstring says why)."""

    def __init__(self, py_func, py_file: str):
        rel = Path(py_file).resolve().relative_to(PACKAGE)
        self._lineno = py_func.__code__.co_firstlineno
        folder = "_".join(rel.parent.parts) or "comanwalk"
        self._cache_path = os.path.join(config.CACHE_DIR, f"kernels-{kernel_digest()[:20]}", folder)

    def get_cache_path(self) -> str:
        return self._cache_path

    def get_source_stamp(self):
        return kernel_digest()

    def get_disambiguator(self) -> str:
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func, py_file):
        if not config.CACHE_DIR:
            return None
        try:
            path = Path(py_file).resolve()
        except OSError:
            return None
        if PACKAGE not in path.parents or str(path.relative_to(PACKAGE)) not in KERNEL_SOURCES:
            return None
        self = cls(py_func, py_file)
        try:
            self.ensure_cache_path()
        except OSError:  # not writable: numba's other locators are tried
            return None
        return self


def install() -> None:
    """Put :class:`KernelCacheLocator` first among numba's cache locators (idempotent)."""
    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # numba < 0.60: private
    classes = impl._locator_classes
    if KernelCacheLocator not in classes:
        classes.insert(0, KernelCacheLocator)
