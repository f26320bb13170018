"""A Dask worker preload (``dask worker ... --preload rope_sim.sweep.dask_worker``).

It imports what a sweep task needs while the worker starts, so the first task a worker gets
does not spend about half a second importing rope_sim, pymunk and numba before its run.
"""
from __future__ import annotations


def dask_setup(worker) -> None:  # Dask calls this once, in the worker process, at its start
    from . import task  # noqa: F401 - the import is the point
