"""Run a list of independent tasks on a local process pool or a Dask cluster.

``run_tasks(fn, items, ...)`` calls ``fn(item)`` once per item and yields ``(index, Outcome)`` as
runs finish. A run's own failure (an exception, its time limit) becomes a failed Outcome and the
sweep goes on; a run whose worker process died is run again (pool.py, dask_backend.py).
``fn`` must be importable by the workers (a module-level function).
"""
from __future__ import annotations

import os
import signal
import socket
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator, Sequence

# One compute thread per worker: a pool of N processes on N cores must not also start N BLAS
# or numba threads each.
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS",
               "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


class TimeLimit(BaseException):
    """Raised inside a run that exceeded its time limit (a BaseException: ``except Exception``
    in the run's own code must not swallow it)."""


@dataclass
class Outcome:
    ok: bool
    value: Any = None
    error: str = ""  # "exception: ...", "time limit: ...", "worker lost: ..."
    wall: float = 0.0  # the run's own wall time, measured in the worker
    host: str = ""
    lost: int = 0  # times the run's worker died under it before this outcome
    trace: str = field(default="", repr=False)


_local = threading.local()  # the current run's deadline, per thread (a Dask worker may have several)


def check_deadline() -> None:
    """Raise TimeLimit when the current run is past its limit (long loops call this; the local
    pool also enforces the limit with a timer signal, Dask's worker threads cannot)."""
    deadline = getattr(_local, "deadline", None)
    if deadline is not None and time.perf_counter() > deadline:
        raise TimeLimit("time limit")


def _on_alarm(signum, frame):
    raise TimeLimit("time limit")


def call(fn: Callable, item: Any, time_limit: float | None) -> Outcome:
    """Run one task in the worker, turning its failure into an Outcome."""
    use_alarm = bool(time_limit) and hasattr(signal, "setitimer") and _main_thread()
    t0 = time.perf_counter()
    _local.deadline = t0 + time_limit if time_limit else None
    old = None
    try:
        if use_alarm:
            old = signal.signal(signal.SIGALRM, _on_alarm)
            signal.setitimer(signal.ITIMER_REAL, time_limit)
        try:
            value = fn(item)
        finally:
            if use_alarm:
                signal.setitimer(signal.ITIMER_REAL, 0)
                signal.signal(signal.SIGALRM, old)
        return Outcome(True, value, wall=time.perf_counter() - t0, host=socket.gethostname())
    except TimeLimit:
        return Outcome(False, None, f"time limit: stopped after {time_limit:g} s",
                       wall=time.perf_counter() - t0, host=socket.gethostname())
    except Exception as e:  # noqa: BLE001 - a run's own failure is data, the sweep goes on
        return Outcome(False, None, f"exception: {type(e).__name__}: {e}", wall=time.perf_counter() - t0,
                       host=socket.gethostname(), trace=traceback.format_exc(limit=8))
    finally:
        _local.deadline = None


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def run_tasks(fn: Callable, items: Sequence, *, workers: int | None = None, scheduler: str | None = None,
              time_limit: float | None = None, progress: bool | None = None, desc: str = "sweep",
              inline: bool = True) -> Iterator[tuple[int, Outcome]]:
    """Yield ``(index, Outcome)`` for every item, in completion order.

    ``scheduler``: a Dask scheduler address (``tcp://host:port``); otherwise a local pool of
    ``workers`` processes (default: all cores). ``workers=1`` with ``inline`` runs in this
    process, exactly as a plain loop would. ``progress``: a tqdm bar (default: only when stderr
    is a terminal).
    """
    items = list(items)
    if progress is None:
        progress = sys.stderr.isatty()
    bar = _bar(len(items), desc) if progress else None
    try:
        if scheduler:
            from .dask_backend import run_dask

            gen = run_dask(fn, items, scheduler, time_limit)
        elif inline and (workers or default_workers()) == 1:
            gen = ((i, call(fn, it, time_limit)) for i, it in enumerate(items))
        else:
            from .pool import run_pool

            gen = run_pool(fn, items, workers or default_workers(), time_limit)
        for i, out in gen:
            if bar is not None:
                bar.update(1)
            yield i, out
    finally:
        if bar is not None:
            bar.close()


def run_all(fn: Callable, items: Sequence, *, longest_first: Callable | None = None, **kw) -> list[Outcome]:
    """The outcomes of run_tasks in the order of ``items``. ``longest_first(item)``: an estimate
    of an item's cost; the costliest start first, so that no long run is left for the end while
    the other workers idle."""
    items = list(items)
    order = list(range(len(items)))
    if longest_first is not None:
        order.sort(key=lambda i: -longest_first(items[i]))
    out: list[Outcome | None] = [None] * len(items)
    for j, o in run_tasks(fn, [items[i] for i in order], **kw):
        out[order[j]] = o
    return out  # type: ignore[return-value]


def _bar(total: int, desc: str):
    from tqdm import tqdm

    class Bar(tqdm):
        monitor_interval = 0  # no monitor thread: the local pool forks its workers only without one

    return Bar(total=total, desc=desc, leave=False, dynamic_ncols=True)
