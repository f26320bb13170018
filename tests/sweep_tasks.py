"""Tasks for the sweep runner's tests: module-level functions that the pool's workers (forked or
spawned) and Dask's workers can import (Dask's need ``tests/`` on their PYTHONPATH)."""
from __future__ import annotations

import os
import signal
import time


def stuck_at_1(x):
    """Ignores its timer signal when x == 1, as a run stuck in compiled code would."""
    if x == 1:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
        time.sleep(60)
    return x


def die_once(arg):
    """``(x, marker, at)``: kills its own worker process the first time run ``at`` comes, as the
    file ``marker`` records (so any process sees it); otherwise returns x + 100."""
    x, marker, at = arg
    if x == at and not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(1)
    return x + 100
