"""A Dask scheduler and workers on this machine, every socket on 127.0.0.1 (tests, benchmarks).

It starts Dask's own command-line scheduler and workers as child processes (``dask scheduler``,
``dask worker``), exactly as a user would on a cluster, with every address bound to loopback.
A user's own cluster is the user's to start; pass its address to ``--scheduler``.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time

LOOPBACK = "127.0.0.1"


class LoopbackCluster:
    """``with LoopbackCluster(2) as c: ... c.address ...``; ``c.pids()`` lists every process."""

    def __init__(self, n_workers: int = 2, start_timeout: float = 90.0):
        self.n_workers = n_workers
        self.start_timeout = start_timeout
        self.scheduler: subprocess.Popen | None = None
        self.workers: list[subprocess.Popen] = []
        self.address = ""
        self._tmp = tempfile.TemporaryDirectory(prefix="rope_sim_dask_")

    def _env(self) -> dict:
        env = dict(os.environ)
        env.setdefault("DASK_DISTRIBUTED__WORKER__DAEMON", "False")
        for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
            env[v] = "1"
        return env

    def _spawn(self, args: list[str], log: str) -> subprocess.Popen:
        out = open(os.path.join(self._tmp.name, log), "wb")
        return subprocess.Popen([sys.executable, "-m", *args], stdout=out, stderr=subprocess.STDOUT,
                                env=self._env(), start_new_session=True)

    def __enter__(self) -> "LoopbackCluster":
        try:
            self.start()
        except BaseException:
            self.close()
            raise
        return self

    def start(self) -> None:
        sfile = os.path.join(self._tmp.name, "scheduler.json")
        self.scheduler = self._spawn(["distributed.cli.dask_scheduler", "--host", LOOPBACK, "--port", "0",
                                      "--dashboard-address", f"{LOOPBACK}:0", "--scheduler-file", sfile,
                                      "--idle-timeout", "3600"], "scheduler.log")
        deadline = time.monotonic() + self.start_timeout
        while not os.path.exists(sfile):
            if self.scheduler.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"the Dask scheduler did not start: {self.log('scheduler.log')}")
            time.sleep(0.1)
        time.sleep(0.05)  # the file is written in one go, but give the writer its close
        with open(sfile) as f:
            self.address = json.load(f)["address"]
        for k in range(self.n_workers):
            self.add_worker(f"worker-{k}.log")
        from distributed import Client

        with Client(self.address, timeout="30s") as client:
            client.wait_for_workers(self.n_workers, timeout=max(1.0, deadline - time.monotonic()))

    def add_worker(self, log: str) -> subprocess.Popen:
        w = self._spawn(["distributed.cli.dask_worker", self.address, "--host", LOOPBACK, "--nthreads", "1",
                         "--nworkers", "1", "--nanny", "--dashboard-address", f"{LOOPBACK}:0",
                         "--death-timeout", "60", "--no-dashboard", "--preload", "rope_sim.sweep.dask_worker"], log)
        self.workers.append(w)
        return w

    def log(self, name: str) -> str:
        try:
            with open(os.path.join(self._tmp.name, name), errors="replace") as f:
                return f.read()[-2000:]
        except OSError:
            return ""

    def pids(self) -> list[int]:
        """The scheduler, the nannies and the worker processes they started."""
        import psutil

        out = []
        for p in [self.scheduler, *self.workers]:
            if p is None or p.poll() is not None:
                continue
            try:
                proc = psutil.Process(p.pid)
                out.append(proc.pid)
                out += [c.pid for c in proc.children(recursive=True)]
            except psutil.NoSuchProcess:
                pass
        return out

    def close(self) -> None:
        for p in [*self.workers, self.scheduler]:
            if p is not None and p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        for p in [*self.workers, self.scheduler]:
            if p is None:
                continue
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(timeout=5)
        self._tmp.cleanup()

    def __exit__(self, *exc) -> None:
        self.close()
