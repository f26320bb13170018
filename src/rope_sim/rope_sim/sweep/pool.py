"""The local backend: worker processes (multiprocessing), each with its own pipe.

Each worker has a pipe of its own rather than sharing one task queue: a worker killed while
holding a shared queue's lock can hang the whole pool (what concurrent.futures'
ProcessPoolExecutor did here on Python 3.11 when a test killed a worker mid-sweep), and the
parent knows exactly which run a dead worker was running. Each worker holds its current run and
the next one (PREFETCH) while the queue is longer than the pool, so it does not wait for the
parent between runs; a next run is sent ahead only if its message fits the pipe's buffer, as the
parent must never block sending to a busy worker (that worker may itself be blocked sending a
big result to the parent: both would wait for ever). A dead worker's current
run is given to a new worker, and recorded as "worker lost" only after its worker died MAX_LOST
times under it; the run it held next had not started and simply goes back to the queue. A run past
its time limit is stopped by its worker's timer signal, and killed by the parent if it does not
stop (a run stuck inside compiled code).

Workers are forked from this process when it has no other thread and has not loaded a library
that starts native threads (rerun, rclpy): they start in milliseconds with everything this
process imported. Otherwise they are spawned: a fork copies only the forking
thread, so a lock another thread held would stay locked in the child for ever. A forked worker
inherits numpy's OpenBLAS with the parent's thread count, so it sets it to one itself.
"""
from __future__ import annotations

import collections
import multiprocessing as mp
import os
import sys
import threading
import time
from multiprocessing.connection import wait
from multiprocessing.reduction import ForkingPickler
from typing import Callable, Iterator, Sequence

from .runner import THREAD_VARS, Outcome, call

MAX_LOST = 3  # as Dask's default allowed-failures
KILL_GRACE = 10.0  # s past the time limit before the parent kills a run that did not stop itself
PREFETCH = 2  # runs a worker holds: the one it runs and the next
AHEAD_BYTES = 64 * 1024  # a next run's message at most (a Unix socket's send buffer is ~200 kB by default)
MAX_START_FAILURES = 3  # workers in a row that die before they are ready: the pool cannot start


# libraries that run threads of their own, which threading.active_count() does not see
NATIVE_THREADS = ("rerun", "rclpy")


def start_method() -> str:
    if ("fork" in mp.get_all_start_methods() and threading.active_count() == 1
            and not any(m in sys.modules for m in NATIVE_THREADS)):
        return "fork"
    return "spawn"


def _start(conn, inherited) -> None:
    # a forked worker holds copies of this process's ends of the pipes (its own and the other
    # workers'): with them open it would never see this process die (no EOF), and wait for ever
    for c in inherited:
        c.close()
    _serve(conn)


def _serve(conn) -> None:
    for var in THREAD_VARS:
        os.environ[var] = "1"
    one_blas_thread()  # a forked worker's numpy was loaded by the parent: the variables came too late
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
        except OSError:  # the sweep's process is gone
            return
        except Exception as e:  # noqa: BLE001 - an unpicklable result is the run's failure
            conn.send((i, Outcome(False, None, f"exception: the result cannot be sent back: {e}", wall=out.wall,
                                  host=out.host)))


class _Worker:
    def __init__(self, ctx, others: Sequence["_Worker"] = ()):
        saved = {v: os.environ.get(v) for v in THREAD_VARS}
        os.environ.update({v: "1" for v in THREAD_VARS})  # inherited before a spawned child imports numpy
        try:
            self.conn, child = ctx.Pipe(duplex=True)
            inherited = [self.conn, *(w.conn for w in others)] if ctx.get_start_method() == "fork" else []
            self.proc = ctx.Process(target=_start, args=(child, inherited), daemon=True,
                                    name="rope_sim-sweep-worker")
            self.proc.start()
            child.close()
        finally:
            for v, old in saved.items():
                if old is None:
                    os.environ.pop(v, None)
                else:
                    os.environ[v] = old
        self.held: collections.deque[int] = collections.deque()  # the run it is on first
        self.started = 0.0  # when its current run started (as near as the parent can tell)
        self.ready = False

    def give(self, i: int, message: bytes) -> bool:
        try:
            self.conn.send_bytes(message)  # what conn.send would send: the worker's recv unpickles it
        except (BrokenPipeError, OSError):
            return False
        if not self.held:
            self.started = time.monotonic()
        self.held.append(i)
        return True

    def finished(self, i: int) -> None:
        assert self.held and self.held[0] == i, "a worker answers its runs in order"
        self.held.popleft()
        self.started = time.monotonic()  # it goes straight on to the next run it holds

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


def run_pool(fn: Callable, items: Sequence, workers: int, time_limit: float | None,
             method: str | None = None) -> Iterator[tuple[int, Outcome]]:
    if not items:
        return
    ctx = mp.get_context(method or start_method())
    todo = collections.deque(range(len(items)))
    lost = [0] * len(items)
    start_failures = 0
    messages: dict[int, bytes] = {}
    pool: list[_Worker] = []
    for _ in range(max(1, min(workers, len(items)))):
        pool.append(_Worker(ctx, pool))
    try:
        while todo or any(w.held for w in pool):
            _assign(pool, todo, fn, items, time_limit, messages)
            listen = [w.conn for w in pool if w.held or not w.ready]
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
                            w.ready, start_failures = True, 0
                        else:
                            i, out = msg
                            w.finished(i)
                            out.lost = lost[i]
                            done.append((i, out))
                        continue
                stuck = (time_limit and w.held and time.monotonic() - w.started > time_limit + KILL_GRACE)
                if w.proc.sentinel in ready or stuck:
                    w.kill()
                    if not w.ready:
                        start_failures += 1
                        if start_failures >= MAX_START_FAILURES:
                            raise RuntimeError(f"the sweep's worker processes die before they start "
                                               f"({start_failures} in a row, exit code {w.proc.exitcode})")
                    pool[k] = _Worker(ctx, pool)
                    if not w.held:
                        continue
                    i = w.held.popleft()
                    todo.extendleft(reversed(w.held))  # not started: back to the queue, in order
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
            # the workers get their next runs before the caller handles (writes) the results
            _assign(pool, todo, fn, items, time_limit, messages)
            yield from done
    finally:
        for w in pool:
            w.stop()
        for w in pool:
            w.proc.join(2)
            w.kill()


def _assign(pool, todo, fn, items, time_limit, messages: dict) -> None:
    """Every ready worker its current run first, then its next one; no next runs once the queue
    is down to a run per worker, so that none is left waiting behind another at the end, nor
    runs too big to go ahead (the module's docstring). ``messages``: runs pickled but not sent
    yet (a big one waiting at the queue's head is pickled once, not at every look)."""
    for depth in range(1, PREFETCH + 1):
        for w in pool:
            if not todo or (depth > 1 and len(todo) <= len(pool)):
                return
            if w.ready and len(w.held) < depth:
                i = todo[0]
                message = messages.get(i)
                if message is None:
                    message = messages[i] = bytes(ForkingPickler.dumps((i, fn, items[i], time_limit)))
                if w.held and len(message) > AHEAD_BYTES:
                    return  # the queue's head waits for a worker to be free
                todo.popleft()
                if w.give(i, message):
                    del messages[i]
                else:
                    todo.appendleft(i)  # its death is seen by the caller's loop


def one_blas_thread() -> None:
    """Limit the BLAS libraries already loaded in this process (numpy's OpenBLAS) to one thread."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1, user_api="blas")


def _poll(w: _Worker) -> bool:
    try:
        return w.conn.poll()
    except (EOFError, OSError):
        return False
