"""The local backend: worker processes (multiprocessing, spawn), one run at a time each.

Each worker has a pipe of its own rather than sharing one task queue: a worker killed while
holding a shared queue's lock can hang the whole pool (what concurrent.futures'
ProcessPoolExecutor did here on Python 3.11 when a test killed a worker mid-sweep), and with
one run per worker the parent knows exactly which run a dead worker was running. That run is
given to a new worker; it is recorded as "worker lost" only after its worker died MAX_LOST
times under it. A run past its time limit is stopped by its worker's timer signal, and killed
by the parent if it does not stop (a run stuck inside compiled code).
"""
from __future__ import annotations

import collections
import multiprocessing as mp
import os
import time
from multiprocessing.connection import wait
from typing import Callable, Iterator, Sequence

from .runner import THREAD_VARS, Outcome, call

MAX_LOST = 3  # as Dask's default allowed-failures
KILL_GRACE = 10.0  # s past the time limit before the parent kills a run that did not stop itself


def _serve(conn) -> None:
    for var in THREAD_VARS:
        os.environ[var] = "1"
    conn.send("ready")  # the time limit counts from here, not from the process start
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg is None:
            return
        i, fn, item, limit = msg
        out = call(fn, item, limit)
        try:
            conn.send((i, out))
        except Exception as e:  # noqa: BLE001 - an unpicklable result is the run's failure
            conn.send((i, Outcome(False, None, f"exception: the result cannot be sent back: {e}", wall=out.wall,
                                  host=out.host)))


class _Worker:
    def __init__(self, ctx):
        saved = {v: os.environ.get(v) for v in THREAD_VARS}
        os.environ.update({v: "1" for v in THREAD_VARS})  # inherited before the child imports numpy
        try:
            self.conn, child = ctx.Pipe(duplex=True)
            self.proc = ctx.Process(target=_serve, args=(child,), daemon=True, name="rope_sim-sweep-worker")
            self.proc.start()
            child.close()
        finally:
            for v, old in saved.items():
                if old is None:
                    os.environ.pop(v, None)
                else:
                    os.environ[v] = old
        self.task: int | None = None
        self.started = 0.0
        self.ready = False

    def give(self, i: int, fn, item, limit) -> bool:
        try:
            self.conn.send((i, fn, item, limit))
        except (BrokenPipeError, OSError):
            return False
        self.task, self.started = i, time.monotonic()
        return True

    def stop(self) -> None:
        try:
            self.conn.send(None)
        except (BrokenPipeError, OSError):
            pass

    def kill(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(5)
        self.conn.close()


def run_pool(fn: Callable, items: Sequence, workers: int, time_limit: float | None) -> Iterator[tuple[int, Outcome]]:
    if not items:
        return
    ctx = mp.get_context("spawn")  # no inherited threads or locks from the caller
    todo = collections.deque(range(len(items)))
    lost = [0] * len(items)
    pool = [_Worker(ctx) for _ in range(max(1, min(workers, len(items))))]
    try:
        while todo or any(w.task is not None for w in pool):
            _assign(pool, todo, fn, items, time_limit)
            listen = [w.conn for w in pool if w.task is not None or not w.ready]
            ready = set(wait(listen + [w.proc.sentinel for w in pool], timeout=1.0))
            done = []
            for k, w in enumerate(pool):
                if w.conn in ready or (w.proc.sentinel in ready and _poll(w)):
                    try:
                        msg = w.conn.recv()
                    except (EOFError, OSError):
                        ready.add(w.proc.sentinel)
                    else:
                        if msg == "ready":
                            w.ready = True
                        else:
                            i, out = msg
                            w.task = None
                            out.lost = lost[i]
                            done.append((i, out))
                        continue
                stuck = (time_limit and w.task is not None
                         and time.monotonic() - w.started > time_limit + KILL_GRACE)
                if w.proc.sentinel in ready or stuck:
                    i = w.task
                    w.kill()
                    pool[k] = _Worker(ctx)
                    if i is None:
                        continue
                    if stuck:
                        done.append((i, Outcome(False, None, f"time limit: killed after {time_limit:g} s + "
                                                             f"{KILL_GRACE:g} s", wall=time.monotonic() - w.started)))
                        continue
                    lost[i] += 1
                    if lost[i] >= MAX_LOST:
                        done.append((i, Outcome(False, None, f"worker lost: the worker process died {lost[i]} "
                                                             "times while running this run", lost=lost[i])))
                    else:
                        todo.appendleft(i)
            # the idle workers get their next run before the caller handles (writes) the results
            _assign(pool, todo, fn, items, time_limit)
            yield from done
    finally:
        for w in pool:
            w.stop()
        for w in pool:
            w.proc.join(2)
            w.kill()


def _assign(pool, todo, fn, items, time_limit) -> None:
    for w in pool:
        if w.ready and w.task is None and todo:
            i = todo.popleft()
            if not w.give(i, fn, items[i], time_limit):
                todo.appendleft(i)  # its death is seen by the caller's loop


def _poll(w: _Worker) -> bool:
    try:
        return w.conn.poll()
    except (EOFError, OSError):
        return False
