"""The split of the parameter table between the simulation and the ``sim`` node (no rclpy).

Rows of scope ``core`` live in the World (``world.params``); rows of scope ``ros`` are settings of
the node (pacing, input, recording, the level file). :class:`ParamUpdate` checks a set from
either node against both, all or nothing, before anything changes.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from rope_sim.core import params as P

from .sim_core import resolve_level

__all__ = ["split", "current_values", "ParamUpdate"]


def split(values: Mapping[str, Any]) -> tuple[dict, dict]:
    """(core values, ros values) of the defaults updated with ``values``; cross-checked."""
    full = P.defaults()
    full.update(values)
    P.check_cross(full)
    core = {k: v for k, v in full.items() if P.SPECS[k].scope == "core"}
    ros = {k: v for k, v in full.items() if P.SPECS[k].scope == "ros"}
    return core, ros


def current_values(node: str, ros: Mapping[str, Any], core: Mapping[str, Any]) -> dict[str, Any]:
    """The values in effect of the parameters ``node`` owns."""
    return {spec.name: (ros if spec.scope == "ros" else core)[spec.name]
            for spec in P.PARAMS if spec.node == node}


@dataclass
class ParamUpdate:
    """A checked update: ``core`` for the World, ``ros`` for the node, ``level`` (a loaded Level)
    when the level changes, ``merged_core`` the World's values after it."""

    core: dict
    ros: dict
    level: Any
    merged_core: dict

    @classmethod
    def check(cls, updates: Mapping[str, Any], core_now: Mapping[str, Any]) -> "ParamUpdate":
        """Raises ParamError/ValueError with the reason; nothing is changed either way."""
        core = {k: v for k, v in updates.items() if P.SPECS[k].scope == "core"}
        ros = {k: P.check_value(k, v) for k, v in updates.items() if P.SPECS[k].scope == "ros"}
        level = resolve_level(updates["level"]) if "level" in updates else None
        merged = P.validate_updates(core_now, core)  # raises before any change
        return cls(core, ros, level, {k: v for k, v in merged.items() if P.SPECS[k].scope == "core"})
