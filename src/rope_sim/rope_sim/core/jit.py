"""Compiled kernels for the hot path: numba's ``njit`` from PyPI wheels, cached on disk.

A kernel is a plain Python function of loops over float arrays and scalars. ``kernel`` compiles
it with numba (nopython mode, no fastmath, so it keeps IEEE arithmetic in the order written).
With ``ROPE_SIM_JIT=0`` in the environment it returns the function unchanged: the same source then
runs as plain Python, the reference the tests compare the compiled path with, so there is one
solver and not two kept in step by hand.

Compiled code is cached (``cache=True``): numba writes it beside the source in ``__pycache__``,
or, when the install is read-only, in a user cache directory (numba's own fallback;
``NUMBA_CACHE_DIR`` overrides both). numba ships manylinux wheels, so no compiler is needed.
"""
from __future__ import annotations

import os
from typing import Callable, TypeVar

F = TypeVar("F", bound=Callable)

ENABLED = os.environ.get("ROPE_SIM_JIT", "1").strip().lower() not in ("0", "false", "no", "off")

KERNELS: list = []  # every kernel made so far (numba dispatchers, or the plain functions)


def kernel(fn: F) -> F:
    """Compile ``fn`` with numba (cached), or return it as it is when the JIT is off.

    numba compiles a kernel lazily, on its first call (or loads it from the cache then), once
    per argument type signature: a rope model the scene does not use costs nothing.
    """
    if not ENABLED:
        KERNELS.append(fn)
        return fn
    import numba

    compiled = numba.njit(cache=True, nogil=True)(fn)
    KERNELS.append(compiled)
    return compiled


def cache_stats() -> dict[str, tuple[int, int]]:
    """Per kernel that has run: (signatures loaded from the on-disk cache, signatures compiled
    because the cache had none). Empty with the JIT off."""
    out = {}
    for k in KERNELS:
        stats = getattr(k, "stats", None)
        if stats is not None and k.signatures:
            out[f"{k.py_func.__module__}.{k.py_func.__name__}"] = (
                sum(stats.cache_hits.values()), sum(stats.cache_misses.values()))
    return out


def python_version(fn: Callable) -> Callable:
    """The plain-Python function behind a kernel (the kernel itself when the JIT is off)."""
    return getattr(fn, "py_func", fn)
