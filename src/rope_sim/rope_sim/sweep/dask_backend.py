"""The Dask distributed backend of the sweep runner (``--scheduler tcp://host:port``).

Runs go to Dask in chunks of a few (``chunks``): each Dask task costs a few milliseconds of
scheduling and transport on top of the runs it carries, as much as a short run itself. A chunk
calls ``runner.call`` for each of its runs, so a run's own failure comes back as that run's
failed Outcome and the rest of the chunk goes on. A worker that dies is Dask's business: its
scheduler gives the chunk to another worker (up to ``distributed.scheduler.allowed-failures``
times, 3 by default); a chunk Dask gives up on is sent again run by run, so that only a run that
kills its workers comes back as "worker lost", not the runs that shared its chunk. Runs the dead
worker had finished inside the chunk were never delivered, and run again. The scheduler and the workers
need rope_sim importable (the same version; the scheduler unpickles the tasks too), and should be
started with ``--nthreads 1`` (one compute thread per worker; Dask's nanny already sets
OMP/MKL/OPENBLAS_NUM_THREADS=1 in the processes it starts) and ``--preload
rope_sim.sweep.dask_worker`` (the imports at the worker's start, not in its first task).
"""
from __future__ import annotations

import uuid
from typing import Callable, Iterator, Sequence

from .runner import Outcome, call

MAX_CHUNK = 8  # runs per Dask task at most: a lost worker redoes at most this many
SHARE = 4  # a chunk is at most 1/SHARE of what is left per worker thread


def chunks(n_items: int, threads: int) -> list[range]:
    """Consecutive chunks that shrink towards the end (guided scheduling): big while many runs
    are left, single runs at the end, so the workers finish together."""
    out, start = [], 0
    while start < n_items:
        size = max(1, min(MAX_CHUNK, (n_items - start) // (SHARE * max(1, threads))))
        out.append(range(start, min(start + size, n_items)))
        start += size
    return out


def call_chunk(fn: Callable, items: Sequence, time_limit) -> list[Outcome]:
    return [call(fn, item, time_limit) for item in items]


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

        def submit(index: range, key: str):
            fut = client.submit(call_chunk, fn, [items[i] for i in index], time_limit, key=key, pure=False)
            futures[fut] = index
            return fut

        for index in chunks(len(items), sum(client.nthreads().values())):
            submit(index, f"rope-sim-runs-{tag}-{index.start}")
        done = as_completed(list(futures), loop=client.loop)
        for fut in done:
            index = futures.pop(fut)
            try:
                outs = fut.result()
            except KilledWorker as e:
                if len(index) > 1:  # each run alone: only a run that kills its workers is lost
                    for i in index:
                        done.add(submit(range(i, i + 1), f"rope-sim-run-{tag}-{i}-alone"))
                    fut.release()
                    continue
                outs = [Outcome(False, None, f"worker lost: {e}")]
            except FutureCancelledError as e:
                outs = [Outcome(False, None, f"worker lost: cancelled ({e})") for _ in index]
            fut.release()
            yield from zip(index, outs)


def cluster_threads(address: str) -> int:
    """Worker threads of the cluster at ``address`` (the sweep's parallelism there)."""
    from distributed import Client

    with Client(address, timeout="30s", set_as_default=False) as client:
        return sum(client.nthreads().values())
