"""Checks of the ``sim`` node's settings that name things outside the process (no rclpy):
``record.path`` (a file to write), ``record.live`` (a viewer to reach) and ``level`` (a map to
load). The running simulation itself is :class:`.session.SimSession`.
"""
from __future__ import annotations

import os

from rope_sim.core.level import Level, LevelError, load_level

__all__ = ["check_record_path", "check_live_spec", "resolve_level"]


# --- recording settings --------------------------------------------------------------------------

def check_record_path(path: str) -> str | None:
    """Why ``record.path`` cannot be written, or None (nothing is created here)."""
    p = os.path.abspath(os.path.expanduser(path))
    if os.path.isdir(p):
        return f"record.path {path!r} is a directory"
    parent = os.path.dirname(p) or "."
    if not os.path.isdir(parent):
        return f"record.path {path!r}: folder {parent} does not exist"
    if os.path.exists(p) and not os.access(p, os.W_OK):
        return f"record.path {path!r} is not writable"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"record.path {path!r}: folder {parent} is not writable"
    return None


def check_live_spec(spec: str) -> str | None:
    """Why ``record.live`` is unusable, or None (the one check: adapters/live_target.py)."""
    from rope_sim.adapters.live_target import live_problem

    return live_problem(spec)


def resolve_level(name: str) -> Level:
    """Load ``level`` (a path or a name in the package's levels/); ValueError with the reason."""
    from rope_sim.paths import find_level

    try:
        path = find_level(name)
    except (FileNotFoundError, OSError, ValueError) as exc:
        raise ValueError(str(exc)) from None
    try:
        return load_level(path)
    except LevelError as exc:
        raise ValueError(f"level {name!r} does not load: {exc}") from None
