"""The Dask distributed backend of the sweep runner (``--scheduler tcp://host:port``).

Each run is one Dask task calling ``runner.call``, so the run's own failure comes back as a
failed Outcome. A worker that dies is Dask's business: its scheduler gives the task to another
worker (up to ``distributed.scheduler.allowed-failures`` times, 3 by default), and only then
does the run come back as "worker lost". The scheduler and the workers need rope_sim importable
(the same version; the scheduler unpickles the tasks too),
and should be started with ``--nthreads 1`` (one compute thread per worker; Dask's nanny
already sets OMP/MKL/OPENBLAS_NUM_THREADS=1 in the processes it starts).
"""
from __future__ import annotations

import uuid
from typing import Callable, Iterator, Sequence

from .runner import Outcome, call


def run_dask(fn: Callable, items: Sequence, address: str, time_limit) -> Iterator[tuple[int, Outcome]]:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise RuntimeError("the Dask backend needs 'distributed' (pip install dask==2026.8.0 "
                           "distributed==2026.8.0, the pins of requirements.txt)") from None
    from distributed.client import FutureCancelledError
    from distributed.scheduler import KilledWorker

    tag = uuid.uuid4().hex[:8]
    with Client(address, timeout="30s", set_as_default=False) as client:
        futures = {}
        for i, item in enumerate(items):
            fut = client.submit(call, fn, item, time_limit, key=f"rope-sim-run-{tag}-{i}", pure=False)
            futures[fut] = i
        for fut in as_completed(list(futures), loop=client.loop):
            i = futures[fut]
            try:
                out = fut.result()
            except KilledWorker as e:
                out = Outcome(False, None, f"worker lost: {e}")
            except FutureCancelledError as e:
                out = Outcome(False, None, f"worker lost: cancelled ({e})")
            fut.release()
            yield i, out


def cluster_threads(address: str) -> int:
    """Worker threads of the cluster at ``address`` (the sweep's parallelism there)."""
    from distributed import Client

    with Client(address, timeout="30s", set_as_default=False) as client:
        return sum(client.nthreads().values())
