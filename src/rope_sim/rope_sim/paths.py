"""Where the package's data lives: ``levels/``, ``config/`` and ``scenarios/``.

The same code runs from three layouts:

- a source checkout (``pip install -e src/rope_sim``, ``PYTHONPATH=src/rope_sim`` or
  ``colcon build --symlink-install``): this file is ``<repo>/src/rope_sim/rope_sim/paths.py`` and
  the data is in ``<repo>/levels`` etc., which is used directly so that edits show at once;
- a colcon (or any ament) install: the data is in ``share/rope_sim/<kind>``, found through the
  ament index when the workspace is sourced, else next to the install prefix of this file
  (``<prefix>/lib/pythonX.Y/site-packages/rope_sim/paths.py`` -> ``<prefix>/share/rope_sim``);
- the environment variable ``ROPE_SIM_DATA_DIR``, when set, names a folder holding the three
  kinds and wins over both (for tests and unusual installs).

Only the standard library is needed; ``ament_index_python`` is used when it can be imported.
"""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["KINDS", "PACKAGE", "repo_or_share_dir", "find_level", "list_levels"]

PACKAGE = "rope_sim"
KINDS = ("levels", "config", "scenarios")
LEVEL_SUFFIX = ".tmx"

_HERE = Path(__file__).resolve().parent


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise ValueError(f"unknown data kind {kind!r}; expected one of {', '.join(KINDS)}")


def _checkout_dir(kind: str) -> Path | None:
    # <repo>/src/rope_sim/rope_sim/paths.py: _HERE.parents[0] is src/rope_sim (it holds
    # package.xml) and parents[2] is the repository root.
    parents = _HERE.parents
    if len(parents) < 3 or not (parents[0] / "package.xml").is_file():
        return None
    candidate = parents[2] / kind
    return candidate if candidate.is_dir() else None


def _ament_share_dir(kind: str) -> Path | None:
    try:
        from ament_index_python.packages import get_package_share_directory
    except ImportError:
        return None
    try:
        share = Path(get_package_share_directory(PACKAGE))
    except (LookupError, OSError, ValueError):
        # PackageNotFoundError is a KeyError; an unset AMENT_PREFIX_PATH is an OSError.
        return None
    candidate = share / kind
    return candidate if candidate.is_dir() else None


def _prefix_share_dir(kind: str) -> Path | None:
    # <prefix>/lib/pythonX.Y/site-packages/rope_sim/paths.py -> <prefix>/share/rope_sim/<kind>
    parents = _HERE.parents
    if len(parents) < 4:
        return None
    candidate = parents[3] / "share" / PACKAGE / kind
    return candidate if candidate.is_dir() else None


def repo_or_share_dir(kind: str) -> Path:
    """Return the directory holding the package data of ``kind`` ('levels', 'config', 'scenarios').

    Raises FileNotFoundError, naming the places tried, when none exists.
    """
    _check_kind(kind)
    override = os.environ.get("ROPE_SIM_DATA_DIR")
    if override:
        candidate = Path(override) / kind
        if candidate.is_dir():
            return candidate
        raise FileNotFoundError(f"ROPE_SIM_DATA_DIR={override!r} has no {kind}/ folder")
    for finder in (_checkout_dir, _ament_share_dir, _prefix_share_dir):
        found = finder(kind)
        if found is not None:
            return found
    raise FileNotFoundError(
        f"no {kind}/ folder for {PACKAGE}: not running from a source checkout "
        f"({_HERE.parents[2] / kind if len(_HERE.parents) > 2 else '?'}), and no "
        f"share/{PACKAGE}/{kind} in the ament index or next to {_HERE}"
    )


def list_levels() -> list[str]:
    """File names of the levels shipped with the package, sorted."""
    return sorted(p.name for p in repo_or_share_dir("levels").glob("*" + LEVEL_SUFFIX))


def find_level(name_or_path: str | os.PathLike[str], relative_to: str | os.PathLike[str] | None = None) -> Path:
    """The one rule that turns a level name or path into its file (sim, scenarios, replay).

    - a path (absolute, ``~``, or relative: to ``relative_to`` when given, e.g. the folder of the
      scenario naming it, else to the current folder) that is a file;
    - else a name without a folder part, looked up in the package's ``levels/``: ``'default'``
      and ``'default.tmx'`` both find ``levels/default.tmx``.

    Raises FileNotFoundError saying what was tried (and which levels are shipped).
    """
    raw = os.fspath(name_or_path)
    if not raw.strip():
        raise FileNotFoundError("empty level name")
    path = Path(raw).expanduser()
    if relative_to is not None and not path.is_absolute():
        path = Path(relative_to) / path
    if path.is_file():
        return path.resolve()
    if path.exists():
        raise FileNotFoundError(f"level {raw!r}: {path} is not a file")
    if os.sep in raw or "/" in raw:  # a path, not a name: only that file is meant
        raise FileNotFoundError(f"level {raw!r}: no such file {path}")
    levels = repo_or_share_dir("levels")
    names = [raw] if raw.endswith(LEVEL_SUFFIX) else [raw + LEVEL_SUFFIX, raw]
    for name in names:
        candidate = levels / name
        if candidate.is_file():
            return candidate.resolve()
    shipped = ", ".join(list_levels()) or "none"
    raise FileNotFoundError(
        f"level {raw!r} not found: no file {path}, nor in {levels} (shipped: {shipped})")
