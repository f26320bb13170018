"""Compiled kernels for the hot path: numba's ``njit`` from PyPI wheels, cached on disk.

A kernel is a plain Python function of loops over float arrays and scalars. ``kernel`` compiles
it with numba (nopython mode, no fastmath, so it keeps IEEE arithmetic in the order written).
With ``ROPE_SIM_JIT=0`` in the environment it returns the function unchanged: the same source then
runs as plain Python, the reference the tests compare the compiled path with, so there is one
solver and not two kept in step by hand.

Compiled code is cached (``cache=True``): numba writes it beside the source in ``__pycache__``,
or, when the install is read-only, in a user cache directory (numba's own fallback;
``NUMBA_CACHE_DIR`` overrides both). numba ships manylinux wheels, so no compiler is needed.
numba checks a cached kernel against its own file only, yet the machine code of a kernel holds
the kernels it calls, which may live in other files: so each kernel's cache entry is also stamped
with a digest of every kernel source file (``SOURCES``), and any change to a kernel recompiles
every kernel that may have inlined it instead of loading stale code.

A kernel called from another kernel is specialized on its arguments' types, never on their
values: a constant argument (``max_abs(r, 0, n, 1)``) would otherwise compile a specialization of
its own for each constant (numba types a literal as ``Literal[int](0)``), the same machine code
for a second time.
"""
from __future__ import annotations

import hashlib
import os
import threading
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, TypeVar

F = TypeVar("F", bound=Callable)

ENABLED = os.environ.get("ROPE_SIM_JIT", "1").strip().lower() not in ("0", "false", "no", "off")

KERNELS: list = []  # every kernel made so far (numba dispatchers, or the plain functions)
_LOCAL = threading.local()  # .cache_only: this thread may load kernels from the cache, not compile


def kernel_sources_digest(root: Path = Path(__file__).parent) -> str:
    """A digest of the files under ``root`` (the core package) that define kernels."""
    h = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        text = path.read_bytes()
        if b"@kernel" in text:
            h.update(path.relative_to(root).as_posix().encode() + b"\0" + text)
    return h.hexdigest()[:16]


SOURCES = kernel_sources_digest() if ENABLED else ""


class NotCached(RuntimeError):
    """A kernel would have compiled inside ``cache_only()``: the cache has no such specialization."""


if ENABLED:
    from numba.core import types
    from numba.core.registry import CPUDispatcher

    class Kernel(CPUDispatcher):
        """numba's CPU dispatcher (what ``numba.njit`` makes), typing calls from other kernels
        without literal values (module docstring)."""

        def get_call_template(self, args, kws):
            return super().get_call_template(tuple(types.unliteral(a) for a in args),
                                             {k: types.unliteral(v) for k, v in kws.items()})


def kernel(fn: F) -> F:
    """Compile ``fn`` with numba (cached), or return it as it is when the JIT is off.

    numba compiles a kernel lazily, on its first call (or loads it from the cache then), once
    per argument type signature: a rope model the scene does not use costs nothing.
    """
    if not ENABLED:
        KERNELS.append(fn)
        return fn
    options = {"nopython": True, "nogil": True, "boundscheck": None}  # numba.njit(nogil=True)'s
    compiled = Kernel(py_func=fn, locals={}, targetoptions=options)
    compiled.enable_caching()
    _stamp_with_sources(compiled)
    _refuse_in_cache_only(compiled)
    KERNELS.append(compiled)
    return compiled


def _stamp_with_sources(dispatcher) -> None:
    """Make the kernel's cache index valid only for these kernel sources (module docstring):
    numba stores the stamp in the index and treats an index with another stamp as empty."""
    cache_file = dispatcher._cache._cache_file
    cache_file._source_stamp = (cache_file._source_stamp, SOURCES)


def _refuse_in_cache_only(dispatcher) -> None:
    """Make ``dispatcher`` raise NotCached instead of compiling while its thread is in
    ``cache_only()`` (numba tries its disk cache first, then calls the compiler)."""
    compiler = dispatcher._compiler
    compile_ = compiler.compile

    def compile_unless_cache_only(args, return_type):
        if getattr(_LOCAL, "cache_only", False):
            raise NotCached(f"{dispatcher.py_func.__qualname__}{tuple(args)} is not in the cache")
        return compile_(args, return_type)

    compiler.compile = compile_unless_cache_only


@contextmanager
def cache_only():
    """Within this block (in this thread), kernels load from the on-disk cache or raise NotCached;
    nothing compiles. Other threads compile as usual."""
    before = getattr(_LOCAL, "cache_only", False)
    _LOCAL.cache_only = True
    try:
        yield
    finally:
        _LOCAL.cache_only = before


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


_DIRECT: dict = {}  # kernel -> its compiled entry point (direct)


def direct(fn: Callable) -> Callable:
    """The compiled entry point of a kernel with exactly one compiled signature: a call without
    numba's dispatch, which types every argument on every call (about 0.4 µs of a call with 28
    arguments). The caller must pass that signature's types (the entry point converts a Python
    number to the parameter's type and refuses an array of another type). ``fn`` itself while it
    has no compiled signature or several, and when the JIT is off."""
    entry = _DIRECT.get(fn)
    if entry is not None:
        return entry
    overloads = getattr(fn, "overloads", None)
    if not overloads or len(overloads) != 1:
        return fn
    entry = _DIRECT[fn] = next(iter(overloads.values())).entry_point
    return entry


def python_version(fn: Callable) -> Callable:
    """The plain-Python function behind a kernel (the kernel itself when the JIT is off)."""
    return getattr(fn, "py_func", fn)
