"""Generate levels/playground.tmx: one screen with every level-object type (docs/objects.md).

Same frame as the default level (1600 x 896 px, 16 px tiles, 50 px per metre, spawn on the floor):
a platform gliding under the ceiling to hook, a light crate on the floor to reel in, a heavy crate
that pulls you instead, a conveyor, a lever on a post, an elevator on a polyline path, and plain
blocks to swing from and wrap around. The layout below is the single source of the map;
tests/core/test_objects.py checks the committed file matches it.

    python -m rope_sim.tools.make_playground_level            # rewrite levels/playground.tmx
    python -m rope_sim.tools.make_playground_level --check    # exit 1 if the file is out of date
"""
from __future__ import annotations

import sys

from .make_default_level import ROWS, TILE_PX, generator_main, spawn_xml, tmx_xml
from .make_default_level import grid as features_grid

# Solid rectangles in tiles, (col0, row0, col1, row1) half-open, row 0 = BOTTOM row (0.32 m tiles).
FEATURES: dict[str, tuple[int, int, int, int]] = {
    "floor": (0, 0, 100, 2),            # top surface y = 0.64
    "ceiling": (0, 55, 100, 56),        # underside y = 17.6
    "left_wall": (0, 2, 1, 55),         # inner face x = 0.32
    "right_wall": (99, 2, 100, 55),     # inner face x = 31.68
    "left_block": (6, 28, 18, 30),      # floating, x 1.92 .. 5.76, y 8.96 .. 9.6: swing from it
    "peg": (44, 22, 46, 24),            # 2 x 2 tiles at x 14.08 .. 14.72, y 7.04 .. 7.68: wrap round it
    "lever_post": (81, 2, 82, 8),       # x 25.92 .. 26.24, top y = 2.56: carries the lever
    "right_slab": (70, 44, 90, 46),     # floating, x 22.4 .. 28.8, y 14.08 .. 14.72: swing to the lever
}

# Objects in Tiled pixels (x, y of the top-left corner, y down), with typed custom properties.
SPAWN_PX = {"x": 185, "y": (ROWS - 2) * TILE_PX - 30, "width": 30, "height": 30}  # centre x = 4 m
FLOOR_PX = (ROWS - 2) * TILE_PX  # y of the floor's top surface in Tiled pixels (864)
OBJECTS: list[dict] = [
    # A platform gliding 10 m left and right under the ceiling (centre y = 12 m, x 8 .. 18 m): hook it.
    {"name": "ceiling_platform", "type": "platform", "x": 325, "y": 288, "width": 150, "height": 16,
     "props": {"dx": ("float", 10.0), "dy": ("float", 0.0), "speed": ("float", 1.5)}},
    # Light crate (0.5 m, 1 kg) on the floor, 4.75 m right of the spawn: fire right, reel in.
    {"name": "light_crate", "type": "crate", "x": 425, "y": FLOOR_PX - 25, "width": 25, "height": 25,
     "props": {"mass": ("float", 1.0)}},
    # Heavy crate (1 m, 200 kg): reeling in pulls the avatar to it.
    {"name": "heavy_crate", "type": "crate", "x": 625, "y": FLOOR_PX - 50, "width": 50, "height": 50,
     "props": {"mass": ("float", 200.0), "friction": ("float", 0.9)}},
    # Conveyor on the floor, x 17 .. 21 m, top surface y = 0.96 m, moving things to the right.
    {"name": "conveyor", "type": "conveyor", "x": 850, "y": FLOOR_PX - 16, "width": 200, "height": 16,
     "props": {"surface_speed": ("float", 1.5)}},
    # Lever: a 3 m x 0.2 m plank pinned at its centre (26.08, 2.76) m over the post, +-30 degrees.
    {"name": "lever", "type": "lever", "x": 1229, "y": 753, "width": 150, "height": 10,
     "props": {"mass": ("float", 3.0), "min_angle": ("float", -30.0), "max_angle": ("float", 30.0)}},
    # Elevator: a 1.6 m platform going 5 m up and down at x = 29.6 m (a polyline path).
    {"name": "elevator", "type": "platform", "x": 1480, "y": 846, "polyline": "0,0 0,-250",
     "props": {"width": ("float", 1.6), "height": ("float", 0.32), "speed": ("float", 1.0)}},
]


def grid() -> list[list[bool]]:
    """The solid tiles, bottom row first."""
    return features_grid(FEATURES)


def _object_xml(oid: int, obj: dict) -> str:
    attrs = f'id="{oid}" name="{obj["name"]}" type="{obj["type"]}" x="{obj["x"]:g}" y="{obj["y"]:g}"'
    if "width" in obj:
        attrs += f' width="{obj["width"]:g}" height="{obj["height"]:g}"'
    inner = ""
    if obj.get("props"):
        rows = "".join(f'    <property name="{k}" type="{t}" value="{v:g}"/>\n' for k, (t, v) in obj["props"].items())
        inner += f"   <properties>\n{rows}   </properties>\n"
    if "polyline" in obj:
        inner += f'   <polyline points="{obj["polyline"]}"/>\n'
    if not inner:
        return f"  <object {attrs}/>\n"
    return f"  <object {attrs}>\n{inner}  </object>\n"


def render_tmx() -> str:
    """The playground as Tiled 1.10 XML: the default level's frame plus the object layer."""
    objects = spawn_xml(SPAWN_PX) + "".join(_object_xml(i + 2, o) for i, o in enumerate(OBJECTS))
    return tmx_xml(grid(), objects, len(OBJECTS) + 2)


def main(argv: list[str] | None = None) -> int:
    return generator_main(argv, __doc__, "playground.tmx", render_tmx, "rope_sim.tools.make_playground_level")


if __name__ == "__main__":
    sys.exit(main())
