"""numba's environment, set when comanwalk is imported and before numba loads (stdlib only).

* ``NUMBA_DISABLE_INTEL_SVML=1``: with Intel's SVML library installed numba would vectorize
  ``math.sin`` and its kin with SVML, which rounds unlike the C library; a trial must not
  depend on whether that library is present (:mod:`comanwalk.exact`).
* ``NUMBA_CACHE_DIR``: unless the user set it, the compiled kernels are cached under the
  user's cache directory (:func:`numba_cache_dir`), not inside the checkout; inside it,
  :mod:`comanwalk._numba_cache` files them under a digest of their sources, so that every
  clone of the same code shares them.

Once numba is loaded (imported before comanwalk) nothing is changed;
:func:`comanwalk.exact.check_numba` refuses to run kernels under SVML then.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path


def numba_cache_dir() -> Path:
    """``comanwalk/numba`` under ``$XDG_CACHE_HOME`` (default ``~/.cache``)."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "comanwalk" / "numba"


def configure() -> None:
    """Set the two variables (a no-op once numba is imported)."""
    if "numba" in sys.modules:
        return
    os.environ["NUMBA_DISABLE_INTEL_SVML"] = "1"
    os.environ.setdefault("NUMBA_CACHE_DIR", str(numba_cache_dir()))


configure()
