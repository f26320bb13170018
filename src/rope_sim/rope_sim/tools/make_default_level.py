"""Generate levels/default.tmx (and its tile image levels/black_tile.png).

The default level recreates the prototype's one-screen scene: 1600 px wide, 16 px black tiles,
50 px per metre. The layout below is the single source of the map; docs/levels.md lists the
same features in metres and tests/core/test_level.py checks the committed file matches it.

    python -m rope_sim.tools.make_default_level            # rewrite levels/default.tmx
    python -m rope_sim.tools.make_default_level --check    # exit 1 if the file is out of date
"""
from __future__ import annotations

import argparse
import struct
import sys
import zlib
from pathlib import Path

COLS, ROWS = 100, 56  # 1600 x 896 px: 56.25 rows would fit 900 px, so the map is 4 px shorter
TILE_PX = 16
PIXELS_PER_METER = 50.0
TILE_IMAGE = "black_tile.png"

# Solid rectangles in tiles, (col0, row0, col1, row1) half-open, row 0 = BOTTOM row.
# One tile is 0.32 m, so col c starts at x = 0.32 c m and row r at y = 0.32 r m.
FEATURES: dict[str, tuple[int, int, int, int]] = {
    "floor": (0, 0, 100, 2),            # 2 tiles thick: top surface y = 0.64
    "ceiling": (0, 55, 100, 56),        # underside y = 17.6
    "left_wall": (0, 2, 1, 55),         # inner face x = 0.32
    "right_wall": (99, 2, 100, 55),     # inner face x = 31.68
    # The main anchor: a T-shaped overhang hanging from the middle of the ceiling. Its
    # underside (y = 15.04, x 10.88 .. 21.12) is centred on x = 16; a 6 m pendulum from it
    # bottoms out at y = 9.04, over 8 m above the floor, and nothing else is in its swing.
    "overhang_slab": (34, 47, 66, 49),  # x 10.88 .. 21.12, y 15.04 .. 15.68
    "overhang_stem": (48, 49, 52, 55),  # x 15.36 .. 16.64, y 15.68 .. 17.6 (joins the ceiling)
    "left_block": (16, 26, 28, 29),     # floating, right above the spawn
    "right_block": (76, 26, 88, 29),    # floating, mirror-ish of the left one
    "pillar": (68, 2, 70, 15),          # stands on the floor, top y = 4.8
    "stalactite": (72, 44, 74, 55),     # hangs from the ceiling, bottom y = 14.08
    "ledge": (93, 16, 99, 17),          # sticks out of the right wall at y 5.12 .. 5.44
    "peg": (40, 20, 42, 22),            # isolated 2x2 tiles for wrapping tests
}

# The avatar's start: a 30 x 30 px (0.6 m) rectangle standing on the floor, centre x = 8 m.
SPAWN_PX = {"x": 385, "y": (ROWS - 2) * TILE_PX - 30, "width": 30, "height": 30}


def grid(features: dict | None = None) -> list[list[bool]]:
    """The solid tiles, bottom row first, of ``features`` (name -> (c0, r0, c1, r1), half open;
    this level's by default)."""
    solid = [[False] * COLS for _ in range(ROWS)]
    for c0, r0, c1, r1 in (FEATURES if features is None else features).values():
        for r in range(r0, r1):
            for c in range(c0, c1):
                solid[r][c] = True
    return solid


def spawn_xml(s: dict | None = None) -> str:
    """The spawn object (object id 1): x, y, width, height in Tiled pixels."""
    s = s or SPAWN_PX
    return (f'  <object id="1" name="spawn" type="spawn" x="{s["x"]}" y="{s["y"]}" width="{s["width"]}" '
            f'height="{s["height"]}"/>\n')


def tmx_xml(rows_bottom_up, objects: str, next_object_id: int) -> str:
    """A Tiled 1.10 map in this frame: one CSV tile layer of the grid and one object group."""
    rows_top_down = rows_bottom_up[::-1]  # Tiled stores the top row first
    csv = ",\n".join(",".join("1" if cell else "0" for cell in row) for row in rows_top_down)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<map version="1.10" tiledversion="1.10.2" orientation="orthogonal" renderorder="right-down" \
width="{COLS}" height="{ROWS}" tilewidth="{TILE_PX}" tileheight="{TILE_PX}" infinite="0" \
nextlayerid="3" nextobjectid="{next_object_id}">
 <properties>
  <property name="pixels_per_meter" type="float" value="{PIXELS_PER_METER:g}"/>
 </properties>
 <tileset firstgid="1" name="black" tilewidth="{TILE_PX}" tileheight="{TILE_PX}" tilecount="1" columns="1">
  <image source="{TILE_IMAGE}" width="{TILE_PX}" height="{TILE_PX}"/>
 </tileset>
 <layer id="1" name="terrain" width="{COLS}" height="{ROWS}">
  <data encoding="csv">
{csv}
</data>
 </layer>
 <objectgroup id="2" name="objects">
{objects} </objectgroup>
</map>
"""


def render_tmx() -> str:
    """The map as Tiled 1.10 XML with CSV tile data."""
    return tmx_xml(grid(), spawn_xml(), 2)


def render_png(size: int = TILE_PX) -> bytes:
    """A size x size black 8-bit grayscale PNG (the tileset image, so Tiled can show the map)."""
    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    rows = b"".join(b"\x00" + b"\x00" * size for _ in range(size))  # filter byte 0, then pixels
    return (b"\x89PNG\r\n\x1a\n"
            + chunk(b"IHDR", struct.pack(">IIBBBBB", size, size, 8, 0, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(rows, 9))
            + chunk(b"IEND", b""))


def default_levels_dir() -> Path:
    # In the source tree: src/rope_sim/rope_sim/tools/ -> src/rope_sim/levels (symlink to levels/).
    return Path(__file__).resolve().parents[2] / "levels"


def generator_main(argv, doc: str, name: str, render, module: str) -> int:
    """The command line of a level generator: write levels/<name> (and the tile image) or --check it."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None,
                    help=f"output .tmx path (default: levels/{name} in the source tree)")
    ap.add_argument("--check", action="store_true", help="only check the file is up to date")
    args = ap.parse_args(argv)
    out = args.out or default_levels_dir() / name
    text = render()
    if args.check:
        current = out.read_text(encoding="utf-8") if out.is_file() else None
        if current != text:
            print(f"{out} is out of date; run python -m {module}", file=sys.stderr)
            return 1
        return 0
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    image = out.parent / TILE_IMAGE  # shared by every generated level
    image.write_bytes(render_png())
    print(f"wrote {out} and {image}")
    return 0


def main(argv: list[str] | None = None) -> int:
    return generator_main(argv, __doc__, "default.tmx", render_tmx, "rope_sim.tools.make_default_level")


if __name__ == "__main__":
    sys.exit(main())
