"""Warm-up: compile, or load from numba's on-disk cache, the kernels a rope type needs.

A kernel compiles on its first call: without a warm-up that is the first frame a rope of that
type runs, a stall of seconds on a first start (a fraction of a second from the cache). The ROS
sim calls ``warm_up`` at start, off the step's path; the scenario runner before it starts timing.
Each rope type is warmed with tiny arrays of the same types as the real calls (a different type
would compile a second specialization, not warm the one the step uses).
"""
from __future__ import annotations

import time

import numpy as np

from . import chain_solver, projection
from .contact import BlockSet

KINDS = ("spring", "rigid", "straight")


def _chain() -> None:
    z = np.array([0j, 0.5 - 0.5j, 1.0 - 1.1j, 1.5 - 1.4j])
    w = np.array([0.0, 100.0, 100.0, 0.2])
    rest = np.full(3, 0.7)
    alpha_t = np.full(3, 1e-3)
    for exact, budget in ((0.0, 30), (1e-9, 30), (0.0, 3)):  # Gauss-Newton, settling, full Newton
        lam = np.zeros(3)
        chain_solver.project_closest(z, w, rest, alpha_t, lam, budget, 1e-9, exact=exact, gn_passes=1)
    chain_solver.lengths_converged(z, rest, alpha_t, lam, 1e-6)
    chain_solver.damp(z * 0.1, z, w, np.full(3, 0.01))
    chain_solver.explicit_forces(z, z * 0.1, rest, np.full(3, 1e4), np.full(3, 1.0))
    chain_solver.restore_swing(z, z, z * 0.01j, np.array([0.0, 0.01, 0.01, 5.0]), 1 / 240)

    class _Block:  # a block the middle point sits in
        x0, y0, x1, y1 = 0.4, -0.6, 0.6, -0.4

    radii = np.full(4, 0.05)
    movable = np.array([False, True, True, True])
    BlockSet([_Block()]).push_out(z, radii, movable)


def _straight() -> None:
    z = np.array([0j, 0.6 - 0.5j])
    start = np.array([0j, 0.5 - 0.5j])
    w = np.array([0.0, 0.2])
    rest, alpha_t = np.array([0.7]), np.array([1e-4])
    chain_solver.project(z, w, rest, alpha_t, np.zeros(1), 10, 1e-9, unilateral=True, z_start=start,
                         min_cos=0.999)
    chain_solver.project_closest(z, w, rest, alpha_t, np.zeros(1), 10, 1e-9, unilateral=True)
    chain_solver.damp(z * 0.1, z, w, np.array([0.01]))
    projection.warm_up()


def warm_up(kind: str) -> float:
    """Make the kernels rope type ``kind`` ('spring', 'rigid' or 'straight') uses ready to run:
    compiled, or loaded from the cache. Returns the seconds it took (about 0 once warm)."""
    if kind not in KINDS:
        raise ValueError(f"warm_up: unknown rope type {kind!r} (expected one of {', '.join(KINDS)})")
    t0 = time.perf_counter()
    _straight() if kind == "straight" else _chain()
    return time.perf_counter() - t0
