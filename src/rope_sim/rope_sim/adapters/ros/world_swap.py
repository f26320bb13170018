"""Replacing the World when the ``level`` parameter changes (no rclpy).

The new World starts at the old one's sim time and step count, so /clock never jumps back; the
change is announced by a ``level_loaded`` event of the sim itself (not of the World).
"""
from __future__ import annotations

from typing import Any, Mapping

from rope_sim.core.level import Level
from rope_sim.core.world import World

__all__ = ["replacement_world", "level_loaded_event"]


def replacement_world(old: World, level: Level, core_values: Mapping[str, Any]) -> World:
    world = World(level, core_values)
    world.t, world.steps = old.t, old.steps  # sim time (and /clock) never jumps back
    return world


def level_loaded_event(world: World, level: Level) -> dict:
    return {"t": world.t, "kind": "level_loaded", "level": level.path,
            "width": float(level.width), "height": float(level.height)}
