"""PyBullet, imported without its "pybullet build time" banner.

The C extension writes that banner to stderr when it is first imported. Every comanwalk
command promises a single line on stderr for a usage error, so the import is done once,
here, with file descriptor 2 pointed at /dev/null; later ``import pybullet`` statements get
the cached module and print nothing.
"""

from __future__ import annotations

import os
import sys


def _quiet_import():
    sys.stderr.flush()
    try:
        saved = os.dup(2)
    except OSError:  # no stderr to protect
        import pybullet

        return pybullet
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    return pybullet


pb = _quiet_import()
