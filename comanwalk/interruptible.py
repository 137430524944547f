"""Long compiled calls that do not hold up a signal.

Python runs a signal handler (SIGTERM, Ctrl-C) only in the main thread and only between two
bytecodes, so a compiled kernel that runs for seconds holds the whole process deaf to a
SIGTERM until it returns (measured: a plan with ``gait.pattern.dt_s = 1e-4`` and
``preview_time_s = 10`` spent 13 s in its preview-control kernel and stopped only then).
:func:`call` runs such a kernel in a helper thread while the main thread waits on it in
short joins, during which the handler runs at once: the command stops within a twentieth of
a second and the kernel's thread, a daemon, ends with the process. The kernel must release
the GIL (numba's ``nogil=True``); its arithmetic is unchanged, only the thread it runs on.
Off the main thread (a worker's trial thread, a test's) the call is direct.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

#: How often the waiting main thread wakes to let a pending signal handler run [s].
POLL_S = 0.05


def call(fn: Callable, *args):
    """``fn(*args)``, run so that the main thread keeps handling signals meanwhile (module
    docstring); its result is returned and its exception raised as if called directly."""
    if threading.current_thread() is not threading.main_thread():
        return fn(*args)
    box: dict = {}

    def target():
        try:
            box["value"] = fn(*args)
        except BaseException as exc:  # noqa: BLE001 - handed to the caller unchanged
            box["error"] = exc

    worker = threading.Thread(target=target, name="comanwalk-kernel", daemon=True)
    worker.start()
    while worker.is_alive():
        worker.join(POLL_S)
    if "error" in box:
        raise box["error"]
    return box.get("value")
