"""Warm-up: compile, or load from numba's on-disk cache, the kernels a rope type needs.

A kernel compiles on its first call: without a warm-up that is the first frame a rope of that
type runs, a stall of seconds on a first start (a fraction of a second from the cache). The ROS
sim calls ``warm_up`` at start, off the step's path; the scenario runner before it starts timing.

The kernels are warmed in jobs, each a few calls of the step's own functions on tiny arrays of the
same types as the real calls: a different type or layout would compile a second specialization
the step never uses and leave the step's own to its first frame (``tests/test_warmup.py`` compares
the specializations with a real run's). A start first loads every job from the cache only
(``jit.cache_only``); the jobs the cache cannot serve compile side by side in worker processes that
write the cache (numba compiles one function at a time within a process), and are then loaded.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .. import jit
from . import (body_mirror, chain_solver, contact, elastic_kernels, projection, shape_gate, straight_kernels,
               substep_kernels)
from .contact import BlockSet
from .grip import holds

KINDS = ("spring", "rigid", "straight")
WORKERS_ENV = "ROPE_SIM_WARM_WORKERS"  # most worker processes for a first start; 0 or 1: compile in-process
BUSY_WINDOW_S = 0.1  # s: how long a first start watches the cores' use before it chooses its workers


def _chain_projection() -> None:
    z = np.array([0j, 0.5 - 0.5j, 1.0 - 1.1j, 1.5 - 1.4j])
    w = np.array([0.0, 100.0, 100.0, 0.2])
    chain_solver.project_closest(z, w, np.full(3, 0.7), np.full(3, 1e-3), np.zeros(3), 3, 1e-9, gn_passes=1)
    # the chain rope's whole substep (ChainRope._substep_kernel's argument types)
    m = np.array([0.0, 0.01, 0.01, 5.0])
    for compliant in (True, False):
        substep_kernels.end_tensions(z, np.zeros(3), np.full(3, 0.7), 2e4, 1 / 240, compliant)
    movable = np.array([False, True, True, True])
    blocks = np.array([[0.4], [-0.6], [0.6], [-0.4]])
    memory, slots = np.zeros(80), np.array([-1, 0, 25, 50], dtype=np.int64)  # (BodyMirror's)
    for damped in (True, False):
        substep_kernels.chain_substep(z, z * 0.1, z * 0.0, 1 / 240, w, np.full(3, 0.7), np.full(3, 1e-3),
                                      np.zeros(3), 3, 1e-9, 0.0, 2, chain_solver.REAIM_MAX_PASSES, damped, m, z,
                                      np.full(4, 0.05), movable, blocks, np.zeros(1, dtype=np.int64),
                                      np.array([-9.0, 9.0, -9.0, 9.0]), np.full(3, 0.01), damped, 3, 12, 4)
        substep_kernels.mirrored_substep(memory, slots, 0j, 0j, np.empty_like(z), np.empty_like(z), 0.1, 1e-9,
                                         np.empty_like(z), np.empty_like(z), z * 0.0, 1 / 240, w, np.full(3, 0.7),
                                         np.full(3, 1e-3), np.zeros(3), 3, 1e-9, 2, chain_solver.REAIM_MAX_PASSES,
                                         damped, z, np.full(4, 0.05), movable, blocks, np.zeros(1, dtype=np.int64),
                                         np.array([-9.0, 9.0, -9.0, 9.0]), np.full(3, 0.01), damped, 3, 12, 4, 2e4,
                                         damped)


def _chain_motion() -> None:
    z = np.array([0j, 0.5 - 0.5j, 1.0 - 1.1j, 1.5 - 1.4j])
    w = np.array([0.0, 100.0, 100.0, 0.2])
    for b_h in (np.full(3, 0.01), None):
        chain_solver.projected_velocities(z * 0.1, z, z * 0.99, w, 1 / 240, b_h)
    chain_solver.restore_swing(z, z, z * 0.01j, np.array([0.0, 0.01, 0.01, 5.0]), 1 / 240)
    chain_solver.states_close(z, z, z, z, 1e-9, 1e-9)
    memory, slots = np.zeros(50), np.array([-1, 0, 25], dtype=np.int64)  # (BodyMirror's)
    x, v = np.empty(3, dtype=np.complex128), np.empty(3, dtype=np.complex128)
    body_mirror.gather(memory, slots, 0j, 0j, x, v)
    body_mirror.scatter(memory, slots, x, v)
    chain_solver.state_summary(z, z)
    for nx in (0, 1):  # (a scan of listed blocks, a grid's cells: one specialization)
        shape_gate.gate_flips(z.view(np.float64), np.ones(2, dtype=bool), np.zeros(2, dtype=np.int64), 30, 0.5,
                              1.0, np.zeros((4, 1)), np.zeros(1, dtype=np.intp), np.zeros(2, dtype=np.intp), nx, 1,
                              0.0, 0.0, 2.0, np.zeros((1, 4)), np.zeros(2, dtype=np.int64))
    holds(np.complex128(0.1 + 0.2j), 1.0, 5.0)

    class _Block:  # a block the middle point sits in
        x0, y0, x1, y1 = 0.4, -0.6, 0.6, -0.4

    BlockSet([_Block()]).push_out(z, np.full(4, 0.05), np.array([False, True, True, True]))
    contact.warm_up()  # (a large level's block look-up)


def _explicit_springs() -> None:
    z = np.array([0j, 0.5 - 0.5j, 1.0 - 1.1j])
    chain_solver.explicit_forces(z, z * 0.1, np.full(2, 0.7), np.full(2, 1e4), np.full(2, 1.0))


def _straight() -> None:
    projection.warm_up()
    elastic_kernels.warm_up()
    straight_kernels.warm_up()
    contact.warm_up()  # (the avatar's block look-up on a large level)


@dataclass(frozen=True)
class Job:
    warm: Callable[[], None]
    cost: float  # relative compile time with an empty cache, to share the jobs out among workers


JOBS = {
    "chain projection": Job(_chain_projection, 6.0),
    "chain motion": Job(_chain_motion, 2.5),
    "explicit springs": Job(_explicit_springs, 0.5),
    "straight": Job(_straight, 1.5),
}
_CHAIN = ("chain projection", "chain motion")
NEEDS = {"spring": _CHAIN, "rigid": _CHAIN, "straight": ("straight",)}


def jobs_for(kinds, explicit: bool = False) -> list[str]:
    """The jobs rope types ``kinds`` need; ``explicit``: the spring rope's explicit force law too."""
    out: list[str] = []
    for kind in kinds:
        if kind not in NEEDS:
            raise ValueError(f"warm_up: unknown rope type {kind!r} (expected one of {', '.join(KINDS)})")
        out += [j for j in NEEDS[kind] if j not in out]
    if explicit and any(k == "spring" for k in kinds):
        out.append("explicit springs")
    return out


@dataclass
class Report:
    seconds: float = 0.0
    compiled: list[str] = field(default_factory=list)  # jobs the cache could not serve
    workers: int = 0  # processes they compiled in (0: in this one)
    worker_signatures: list[dict] = field(default_factory=list)  # per worker: kernel -> signatures
    worker_errors: list[str] = field(default_factory=list)  # the end of a failed worker's stderr


def prepare(*kinds: str, explicit: bool = False, workers: int | None = None) -> Report:
    """Make the kernels of rope types ``kinds`` ready to run: loaded from the cache, or compiled
    and then loaded. Jobs compile side by side in up to ``workers`` processes (``_worker_count``;
    0 or 1: in this one). With the JIT off there is nothing to prepare."""
    t0 = time.perf_counter()
    names = jobs_for(kinds, explicit)
    report = Report()
    if jit.ENABLED:
        report.compiled = [j for j in names if not _loads(j)]
        n = min(_worker_count(workers), len(report.compiled)) if report.compiled else 0  # (a cached start never waits)
        if n > 1:
            report.worker_signatures, report.worker_errors = _compile_in_workers(report.compiled, n)
            report.workers = len(report.worker_signatures)
        for name in report.compiled:  # loads what the workers cached; compiles here what they did not
            JOBS[name].warm()
    report.seconds = time.perf_counter() - t0
    return report


def warm_up(*kinds: str, explicit: bool = False, workers: int | None = None) -> float:
    """``prepare``, returning the seconds it took (about 0 once warm)."""
    return prepare(*kinds, explicit=explicit, workers=workers).seconds


def _loads(name: str) -> bool:
    """Whether job ``name`` ran from the cache alone (it compiled nothing)."""
    try:
        with jit.cache_only():
            JOBS[name].warm()
        return True
    except jit.NotCached:
        return False


def _worker_count(workers: int | None) -> int:
    """``workers``, else ``$ROPE_SIM_WARM_WORKERS``, else the cores that are free now (the cores
    less those busy during a BUSY_WINDOW_S look at /proc/stat, or less the load average where that
    cannot tell: on a busy machine more processes only share the same cores, at the extra cost of each
    one's own start and of what every process compiles for itself). Not the load average first:
    it trails a minute behind, and a start just after a busy minute would compile alone on an idle
    machine."""
    if workers is None:
        env = os.environ.get(WORKERS_ENV, "").strip()
        if env:
            try:
                workers = int(env)
            except ValueError:
                raise ValueError(f"{WORKERS_ENV}: expected a whole number, got {env!r}") from None
    if workers is not None:
        return max(0, workers)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    busy = busy_cores()
    if busy is None:
        busy = os.getloadavg()[0] if hasattr(os, "getloadavg") else 0.0
    return max(1, min(cores, round(cores - busy)))


def _proc_stat() -> tuple[int, int]:
    """(all, idle) CPU time of the machine so far, in clock ticks: /proc/stat's first line (user,
    nice, system, idle, iowait, irq, softirq, steal; a hypervisor's steal counts as busy)."""
    with open("/proc/stat") as f:
        ticks = [int(t) for t in f.readline().split()[1:9]]
    return sum(ticks), ticks[3] + ticks[4]


def busy_cores(window: float = BUSY_WINDOW_S, read: Callable[[], tuple[int, int]] = _proc_stat) -> float | None:
    """How many of the machine's cores were busy over the next ``window`` seconds (this process
    sleeps meanwhile), or None where ``read`` fails or the clock did not tick."""
    try:
        all0, idle0 = read()
        time.sleep(window)
        all1, idle1 = read()
    except (OSError, ValueError, IndexError):
        return None
    if all1 <= all0:
        return None
    return (1.0 - (idle1 - idle0) / (all1 - all0)) * (os.cpu_count() or 1)


def share_out(names: list[str], n: int) -> list[list[str]]:
    """The jobs in ``n`` groups of about equal cost: the costliest first, each to the least loaded."""
    groups: list[list[str]] = [[] for _ in range(n)]
    load = [0.0] * n
    for name in sorted(names, key=lambda j: -JOBS[j].cost):
        i = load.index(min(load))
        groups[i].append(name)
        load[i] += JOBS[name].cost
    return [g for g in groups if g]


_WORKER = "import sys; from rope_sim.core.ropes.warm import _worker; _worker(sys.argv[1:])"


def _compile_in_workers(names: list[str], n: int) -> tuple[list[dict], list[str]]:
    """Compile the jobs in ``n`` processes at once, each writing the cache. Returns their kernels'
    signatures (none if any worker failed: the caller then compiles what is missing itself) and
    the failed workers' errors."""
    import rope_sim

    root = os.path.dirname(os.path.dirname(rope_sim.__file__))  # the same package, so the same cache
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p))
    procs = [subprocess.Popen([sys.executable, "-c", _WORKER, *group], env=env, stdin=subprocess.DEVNULL,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for group in share_out(names, n)]
    signatures, errors = [], []
    for p in procs:
        stdout, stderr = p.communicate()
        lines = stdout.strip().splitlines()
        res = json.loads(lines[-1]) if p.returncode == 0 and lines else {}
        if res.get("package") == rope_sim.__file__:
            signatures.append(res["signatures"])
        else:
            errors.append(stderr[-2000:] or f"worker exited {p.returncode} without a result")
    return ([] if errors else signatures), errors


def _worker(names: list[str]) -> None:
    """A worker process: run jobs ``names`` (compiling into the cache), print what it compiled."""
    import rope_sim

    for name in names:
        JOBS[name].warm()
    sigs = {f"{k.py_func.__module__}.{k.py_func.__name__}": [str(s) for s in k.signatures]
            for k in jit.KERNELS if getattr(k, "signatures", None)}
    print(json.dumps({"package": rope_sim.__file__, "signatures": sigs}))
