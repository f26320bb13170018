"""Tests of rope_sim.core.level: the Tiled loader, tile merging, corners and the default level."""
from __future__ import annotations

import base64
import re
import gzip
import math
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from rope_sim.core.level import (MAX_MAP_TILES, Block, Level, LevelError, LevelObject, load_level,
                                 merge_tiles)

ROOT = Path(__file__).resolve().parents[2]
LEVELS = ROOT / "levels"
DEFAULT = LEVELS / "default.tmx"
FIXTURES = Path(__file__).resolve().parents[1] / "data" / "levels"

# ----------------------------------------------------------------------------------------------
# helpers


def blocks_to_cells(level: Level) -> np.ndarray:
    """How many blocks cover each cell (blocks snapped back to grid indices)."""
    ts = level.tile_size
    cover = np.zeros(level.solid.shape, dtype=int)
    for b in level.blocks:
        c0, c1 = round(b.x0 / ts), round(b.x1 / ts)
        r0, r1 = round(b.y0 / ts), round(b.y1 / ts)
        # The block must lie on grid lines, not merely near them.
        assert (b.x0, b.x1, b.y0, b.y1) == pytest.approx((c0 * ts, c1 * ts, r0 * ts, r1 * ts), abs=1e-9)
        assert c0 < c1 and r0 < r1
        cover[r0:r1, c0:c1] += 1
    return cover


def assert_exact_cover(level: Level) -> None:
    cover = blocks_to_cells(level)
    assert cover.max(initial=0) <= 1, "blocks overlap"
    np.testing.assert_array_equal(cover == 1, level.solid)


def rasterise(rects, shape) -> np.ndarray:
    cover = np.zeros(shape, dtype=int)
    for c0, r0, c1, r1 in rects:
        cover[r0:r1, c0:c1] += 1
    return cover


def row_runs(row: np.ndarray) -> list[tuple[int, int]]:
    runs, start = [], None
    for c, v in enumerate(list(row) + [False]):
        if v and start is None:
            start = c
        elif not v and start is not None:
            runs.append((start, c))
            start = None
    return runs


# A small map (top-down gids, as Tiled stores them): border walls, a tile with a flip flag
# (solid) and a cell holding only flip flags (empty: the tile id is 0).
GIDS = np.array([
    [1, 1, 1, 1, 1, 1],
    [1, 0, 0, 0, 0, 1],
    [1, 0, 0, 0x80000001, 0, 1],
    [1, 0, 0x40000000, 0, 0, 1],
    [1, 1, 1, 1, 1, 1],
], dtype=np.uint32)


def encode(gids: np.ndarray, encoding: str, compression: str | None = None) -> tuple[str, str]:
    """(data attributes, data text) for a <data> element."""
    flat = gids.astype("<u4").ravel()
    if encoding == "csv":
        rows = [",".join(str(v) for v in row) for row in gids]
        return 'encoding="csv"', "\n" + ",\n".join(rows) + "\n"
    if encoding == "xml":
        return "", "".join(f'<tile gid="{v}"/>' for v in flat)
    blob = flat.tobytes()
    if compression == "zlib":
        blob = zlib.compress(blob)
    elif compression == "gzip":
        blob = gzip.compress(blob)
    attrs = 'encoding="base64"' + (f' compression="{compression}"' if compression else "")
    return attrs, "\n   " + base64.b64encode(blob).decode() + "\n  "


SPAWN_POINT = '<object id="1" name="spawn" x="24" y="56"><point/></object>'


def tmx(gids: np.ndarray = GIDS, *, encoding: str = "csv", compression: str | None = None,
        map_attrs: dict | None = None, props: str = '<property name="pixels_per_meter" type="float" value="16"/>',
        data: tuple[str, str] | None = None, layer_attrs: str = "", objects: str = SPAWN_POINT,
        layers: str | None = None, root: str = "map") -> str:
    """A .tmx document; every knob can be broken on purpose."""
    rows, cols = gids.shape
    attrs = {"version": "1.10", "orientation": "orthogonal", "renderorder": "right-down",
             "width": str(cols), "height": str(rows), "tilewidth": "16", "tileheight": "16",
             "infinite": "0"}
    for k, v in (map_attrs or {}).items():
        if v is None:
            attrs.pop(k, None)
        else:
            attrs[k] = v
    attr_text = " ".join(f'{k}="{v}"' for k, v in attrs.items())
    data_attrs, data_text = data if data is not None else encode(gids, encoding, compression)
    if layers is None:
        layers = (f' <layer id="1" name="terrain" width="{cols}" height="{rows}" {layer_attrs}>\n'
                  f'  <data {data_attrs}>{data_text}</data>\n </layer>\n')
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<{root} {attr_text}>\n'
            f' <properties>{props}</properties>\n'
            f' <tileset firstgid="1" name="black" tilewidth="16" tileheight="16" tilecount="1" columns="1"/>\n'
            f'{layers}'
            f' <objectgroup id="2" name="objects">{objects}</objectgroup>\n</{root}>\n')


def write(tmp_path: Path, text: str | bytes, name: str = "map.tmx") -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return path


# ----------------------------------------------------------------------------------------------
# the default level: the numbers docs/levels.md promises


@pytest.fixture(scope="module")
def default() -> Level:
    return load_level(DEFAULT)


def test_default_dimensions_and_scale(default):
    assert default.pixels_per_meter == 50.0
    assert default.tile_size == pytest.approx(0.32)
    assert default.solid.shape == (56, 100)
    assert default.width == pytest.approx(32.0)
    assert default.height == pytest.approx(17.92)
    assert default.path == str(DEFAULT)


def test_default_spawn_stands_on_the_floor(default):
    x, y = default.spawn
    assert (x, y) == pytest.approx((8.0, 0.94))
    floor_top = 0.64
    assert y - 0.3 == pytest.approx(floor_top)  # the 0.6 m avatar's bottom touches the floor
    col, row = int(x / default.tile_size), int(y / default.tile_size)
    assert not default.solid[row, col]
    assert default.solid[1, col] and not default.solid[2, col]
    assert default.objects == ()  # the spawn is not repeated among the objects


def test_default_blocks_cover_exactly_the_solid_tiles(default):
    assert_exact_cover(default)


def test_default_shape_counts_before_and_after_merging(default):
    assert default.tile_count == int(default.solid.sum()) == 624
    assert len(default.tile_blocks()) == 624
    assert len(default.blocks) == 13
    assert default.tile_count / len(default.blocks) == pytest.approx(48.0)


@pytest.mark.parametrize("name, rect", [
    ("floor", (0.0, 0.0, 32.0, 0.64)),
    ("ceiling", (0.0, 17.6, 32.0, 17.92)),
    ("left wall", (0.0, 0.64, 0.32, 17.6)),
    ("overhang slab", (10.88, 15.04, 21.12, 15.68)),
    ("overhang stem", (15.36, 15.68, 16.64, 17.6)),
    ("left block", (5.12, 8.32, 8.96, 9.28)),
    ("right block", (24.32, 8.32, 28.16, 9.28)),
    ("pillar", (21.76, 0.64, 22.4, 4.8)),
    ("stalactite", (23.04, 14.08, 23.68, 17.6)),
    ("ledge (with the right wall's row)", (29.76, 5.12, 32.0, 5.44)),
    ("peg", (12.8, 6.4, 13.44, 7.04)),
])
def test_default_documented_features_are_blocks(default, name, rect):
    assert any((b.x0, b.y0, b.x1, b.y1) == pytest.approx(rect, abs=1e-9) for b in default.blocks), name


def test_default_grid_lines_are_the_rounded_pixel_values(default):
    # 47 * 0.32 is 15.040000000000001 in floating point; the loader computes 47 * 16 / 50.
    ys = {b.y0 for b in default.blocks} | {b.y1 for b in default.blocks}
    assert 15.04 in ys and 17.6 in ys


def test_default_floor_and_ceiling_are_single_surfaces(default):
    # The avatar walks on y = 0.64 between the walls: exactly one block has that top edge there.
    under_feet = [b for b in default.blocks if b.y1 == pytest.approx(0.64) and b.x0 < 16.0 < b.x1]
    assert len(under_feet) == 1 and under_feet[0].x0 <= 0.32 and under_feet[0].x1 >= 31.68
    # The whole anchor underside is one edge too.
    anchor = [b for b in default.blocks if b.y0 == pytest.approx(15.04)]
    assert len(anchor) == 1 and (anchor[0].x0, anchor[0].x1) == pytest.approx((10.88, 21.12))


def test_default_six_metre_pendulum_swings_freely_under_the_anchor(default):
    anchor = (16.0, 15.04)
    length, half = 6.0, 0.3  # rope to the avatar's centre; the avatar box is 0.6 m
    lowest_bottom = anchor[1] - length - half
    assert lowest_bottom - 0.64 >= 2.0  # clears the floor by at least 2 m
    # The avatar's box stays clear of every block over a +-60 degree swing.
    for deg in np.linspace(-60.0, 60.0, 121):
        cx = anchor[0] + length * math.sin(math.radians(deg))
        cy = anchor[1] - length * math.cos(math.radians(deg))
        for b in default.blocks:
            overlap = (cx + half > b.x0 and cx - half < b.x1 and cy + half > b.y0 and cy - half < b.y1)
            assert not overlap, (deg, b)


def test_default_peg_is_isolated(default):
    ts = default.tile_size
    c0, r0, c1, r1 = 40, 20, 42, 22
    assert default.solid[r0:r1, c0:c1].all()
    margin = round(2.0 / ts) + 1  # no other solid tile within 2 m of the peg
    around = default.solid[r0 - margin:r1 + margin, c0 - margin:c1 + margin].copy()
    around[margin:margin + (r1 - r0), margin:margin + (c1 - c0)] = False
    assert not around.any()


def test_default_corners(default):
    pts = {(round(x, 6), round(y, 6)) for x, y in default.corners()}
    expected = {
        (0.0, 0.0), (32.0, 0.0), (0.0, 17.92), (32.0, 17.92),               # map outline
        (10.88, 15.04), (21.12, 15.04), (10.88, 15.68), (21.12, 15.68),     # overhang slab
        (5.12, 8.32), (8.96, 8.32), (5.12, 9.28), (8.96, 9.28),             # left block
        (24.32, 8.32), (28.16, 8.32), (24.32, 9.28), (28.16, 9.28),         # right block
        (12.8, 6.4), (13.44, 6.4), (12.8, 7.04), (13.44, 7.04),             # peg
        (21.76, 4.8), (22.4, 4.8),                                          # pillar top
        (23.04, 14.08), (23.68, 14.08),                                     # stalactite tip
        (29.76, 5.12), (29.76, 5.44),                                       # ledge tip
    }
    assert pts == expected
    # Every corner is a vertex of a block, and the array has the promised shape and dtype.
    c = default.corners()
    assert c.shape == (26, 2) and c.dtype == np.float64
    verts = {(round(x, 6), round(y, 6)) for b in default.blocks for x in (b.x0, b.x1) for y in (b.y0, b.y1)}
    assert pts <= verts


def test_default_level_is_up_to_date_with_its_generator():
    from rope_sim.tools import make_default_level as gen

    assert DEFAULT.read_text(encoding="utf-8") == gen.render_tmx()
    np.testing.assert_array_equal(load_level(DEFAULT).solid, np.array(gen.grid(), dtype=bool))
    png = (LEVELS / gen.TILE_IMAGE).read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and png == gen.render_png()


@pytest.mark.parametrize("path", sorted(LEVELS.glob("*.tmx")), ids=lambda p: p.name)
def test_every_shipped_level_loads(path):
    level = load_level(path)
    assert level.path == str(path)
    assert level.tile_count > 0 and level.blocks
    assert_exact_cover(level)
    x, y = level.spawn
    assert 0 < x < level.width and 0 < y < level.height
    assert not level.solid[int(y / level.tile_size), int(x / level.tile_size)]


# ----------------------------------------------------------------------------------------------
# encodings, conversion, objects


ENCODINGS = [("csv", None), ("xml", None), ("base64", None), ("base64", "zlib"), ("base64", "gzip")]


@pytest.mark.parametrize("encoding, compression", ENCODINGS, ids=lambda v: str(v))
def test_encodings_give_identical_grids(tmp_path, encoding, compression):
    rng = np.random.default_rng(7)
    gids = rng.integers(0, 4, size=(9, 13)).astype(np.uint32)
    gids[gids == 3] = 0x80000002  # flipped tiles are still solid
    gids[0, 0] = 0x20000000       # flags without a tile id stay empty
    gids[3, 1] = 0                # the spawn's cell: (24, 56) px -> column 1, row 3 from the top
    level = load_level(write(tmp_path, tmx(gids, encoding=encoding, compression=compression)))
    expected = (gids & 0x0FFFFFFF) != 0
    np.testing.assert_array_equal(level.solid, expected[::-1])
    assert level.tile_count == int(expected.sum())
    assert_exact_cover(level)


def test_coordinate_conversion_puts_row_zero_at_the_bottom(tmp_path):
    # 5 x 4 tiles of 16 px at 32 px/m: 0.5 m tiles, a 2.5 m x 2 m map (80 x 64 px).
    gids = np.zeros((4, 5), dtype=np.uint32)
    gids[0, 3] = 1  # Tiled's top row, fourth column
    obj = ('<object id="1" name="spawn" x="8" y="40" width="16" height="16"/>'
           '<object id="2" name="box" type="crate" x="48" y="0" width="16" height="16"/>')
    level = load_level(write(tmp_path, tmx(gids, objects=obj,
                                           props='<property name="pixels_per_meter" type="float" value="32"/>')))
    assert level.tile_size == 0.5 and (level.width, level.height) == (2.5, 2.0)
    assert level.solid[3, 3] and level.solid.sum() == 1  # Tiled's top row is our last row
    assert level.blocks == (Block(1.5, 1.5, 2.0, 2.0),)
    assert level.tile_blocks() == (Block(1.5, 1.5, 2.0, 2.0),)
    # Spawn rect spans x 8..24 px and y 40..56 px (down): centre (16, 48) px -> (0.5, (64 - 48) / 32).
    assert level.spawn == (0.5, 0.5)
    # The box covers exactly the solid tile's pixels, so its centre is the tile's centre.
    (box,) = level.objects
    assert (box.x, box.y, box.width, box.height) == (1.75, 1.75, 0.5, 0.5)


def test_objects_fixture():
    level = load_level(FIXTURES / "objects.tmx")
    assert level.tile_size == 1.0 and level.pixels_per_meter == 16.0
    # Two tile layers are OR-ed; a flipped gid is solid; flag bits alone are not.
    expected = np.zeros((8, 10), dtype=bool)
    expected[0, :] = True      # 'ground' floor (Tiled's bottom row)
    expected[5, 7] = True      # flipped tile at Tiled row 2
    expected[7, 0] = True      # 'overlay' layer inside a group, Tiled row 0
    np.testing.assert_array_equal(level.solid, expected)
    assert level.spawn == (2.5, 2.0)  # a point object on the edge between two empty cells

    objs = {o.name: o for o in level.objects}
    assert list(objs) == ["marker", "crate", "wheel", "path", "zone", "tile", "label"]
    assert "spawn" not in objs

    marker = objs["marker"]  # the group's and the layer's pixel offsets add up
    assert (marker.x, marker.y, marker.shape, marker.type) == (1.0, 1.0, "point", "marker")

    crate = objs["crate"]
    assert (crate.type, crate.shape) == ("crate", "rect")
    assert (crate.x, crate.y, crate.width, crate.height) == (5.0, 5.5, 2.0, 1.0)
    assert crate.properties == {"mass": 2.5, "stackable": True, "count": 3, "label": "box",
                                "tint": "#ff00ff00", "target": 7, "notes": "line1\nline2",
                                "cfg": {"k": 2}}
    assert type(crate.properties["count"]) is int and type(crate.properties["mass"]) is float

    wheel = objs["wheel"]  # Tiled 1.9 wrote the class as 'class'
    assert (wheel.type, wheel.shape, wheel.x, wheel.y, wheel.width) == ("wheel", "ellipse", 1.5, 6.5, 1.0)

    path = objs["path"]
    assert path.shape == "polyline"
    assert path.polyline == ((2.0, 4.0), (4.0, 4.0), (4.0, 5.0))
    assert (path.x, path.y, path.width, path.height) == (3.0, 4.5, 2.0, 1.0)

    zone = objs["zone"]  # rotated 90 degrees clockwise about its origin
    assert zone.shape == "polygon"
    assert np.allclose(zone.polyline, [(6.0, 2.0), (6.0, 1.0), (5.0, 1.0)])
    assert (zone.x, zone.y, zone.width, zone.height) == pytest.approx((5.5, 1.5, 1.0, 1.0))

    tile = objs["tile"]  # tile objects are anchored at their bottom-left corner
    assert (tile.shape, tile.x, tile.y) == ("tile", 8.5, 4.5)
    assert (objs["label"].shape, objs["label"].x, objs["label"].y) == ("text", 1.0, 7.5)


def test_pixels_per_meter_may_be_an_int_or_a_numeric_string(tmp_path):
    for prop in ('<property name="pixels_per_meter" type="int" value="20"/>',
                 '<property name="pixels_per_meter" value="20"/>'):
        level = load_level(write(tmp_path, tmx(props=prop)))
        assert level.pixels_per_meter == 20.0 and level.tile_size == 0.8


def test_level_is_immutable_and_hashable(default):
    with pytest.raises(ValueError):
        default.solid[0, 0] = False
    with pytest.raises(AttributeError):
        default.width = 1.0  # type: ignore[misc]
    assert hash(default) == hash(load_level(DEFAULT)) and default == load_level(DEFAULT)


def test_path_like_and_bytes_paths(tmp_path):
    p = write(tmp_path, tmx())
    assert load_level(p).solid.shape == load_level(str(p)).solid.shape == load_level(bytes(p)).solid.shape


# ----------------------------------------------------------------------------------------------
# malformed input: always LevelError, naming the file and the problem


def _b64_data(blob: bytes, compression: str | None = None) -> tuple[str, str]:
    attrs = 'encoding="base64"' + (f' compression="{compression}"' if compression else "")
    return attrs, base64.b64encode(blob).decode()


N = GIDS.size
RAW = GIDS.astype("<u4").tobytes()
SPAWN_IN_WALL = '<object id="1" name="spawn" x="8" y="40"><point/></object>'


def with_object(xml: str) -> str:
    """A valid map plus one more object."""
    return tmx(objects=SPAWN_POINT + xml)


def with_spawn_property(xml: str) -> str:
    """A valid map whose spawn carries the property ``xml``."""
    return tmx(objects=SPAWN_POINT.replace("<point/>", f"<point/><properties>{xml}</properties>"))


def csv(text: str) -> tuple[str, str]:
    return 'encoding="csv"', text

MALFORMED = {
    # file and text level
    "empty file": (b"", "not valid XML"),
    "truncated xml": (tmx()[:200], "not valid XML"),
    "garbled xml": ("<map width='3' <<>>", "not valid XML"),
    "binary garbage": (bytes(range(256)) * 4, "not UTF-8"),
    "latin-1 text": (tmx().replace("terrain", "t\u00e9rrain").encode("latin-1"), "not UTF-8"),
    "utf-16 text": (tmx().encode("utf-16"), "not UTF-8"),
    "root is not map": (tmx(root="tileset"), "no <map> element"),
    # map attributes
    "missing width": (tmx(map_attrs={"width": None}), "attribute 'width' missing"),
    "missing tileheight": (tmx(map_attrs={"tileheight": None}), "attribute 'tileheight' missing"),
    "non-numeric height": (tmx(map_attrs={"height": "five"}), "attribute 'height' must be an integer"),
    "zero width": (tmx(map_attrs={"width": "0"}), "map is empty"),
    "negative height": (tmx(map_attrs={"height": "-2"}), "map is empty"),
    "huge map": (tmx(map_attrs={"width": str(MAX_MAP_TILES + 1)}), "limit is 4096x4096"),
    "absurd map": (tmx(map_attrs={"width": "1000000000", "height": "1000000000"}), "limit is 4096x4096"),
    "non-square tiles": (tmx(map_attrs={"tileheight": "8"}), "tiles must be square"),
    "zero tile size": (tmx(map_attrs={"tilewidth": "0", "tileheight": "0"}), "tile size must be positive"),
    # An infinite map's tile data must be in chunks.
    "infinite map without chunks": (tmx(map_attrs={"infinite": "1"}), "of an infinite map has data outside chunks"),
    "isometric map": (tmx(map_attrs={"orientation": "isometric"}), "orientation 'isometric'"),
    "hexagonal map": (tmx(map_attrs={"orientation": "hexagonal"}), "orientation 'hexagonal'"),
    # the scale
    "no pixels_per_meter": (tmx(props=""), "map property 'pixels_per_meter' missing"),
    "zero pixels_per_meter": (tmx(props='<property name="pixels_per_meter" type="float" value="0"/>'),
                              "'pixels_per_meter' must be a finite number > 0"),
    "negative pixels_per_meter": (tmx(props='<property name="pixels_per_meter" type="int" value="-5"/>'),
                                  "'pixels_per_meter' must be a finite number > 0"),
    "nan pixels_per_meter": (tmx(props='<property name="pixels_per_meter" type="float" value="nan"/>'),
                             "'pixels_per_meter' must be a finite number > 0"),
    "text pixels_per_meter": (tmx(props='<property name="pixels_per_meter" value="fifty"/>'),
                              "'pixels_per_meter' must be a finite number > 0"),
    "bool pixels_per_meter": (tmx(props='<property name="pixels_per_meter" type="bool" value="true"/>'),
                              "'pixels_per_meter' must be a finite number > 0"),
    "bad float scale": (tmx(props='<property name="pixels_per_meter" type="float" value="5o"/>'),
                        "property 'pixels_per_meter': expected a number"),
    # layers and data
    "no tile layer": (tmx(layers=""), "no tile layer"),
    "layer without data": (tmx(layers=' <layer id="1" name="terrain" width="6" height="5"/>\n'),
                           "layer 'terrain' has no <data> element"),
    "layer size mismatch": (tmx(layers=' <layer id="1" name="terrain" width="3" height="5">'
                                       '<data encoding="csv">0</data></layer>\n'),
                            "layer 'terrain' is 3x5 tiles but the map is 6x5"),
    "layer offset": (tmx(layer_attrs='offsetx="4"'), "must not be offset"),
    "csv too short": (tmx(data=csv(",".join(["1"] * (N - 1)))), f"has {N - 1} tiles, expected {N}"),
    "csv too long": (tmx(data=csv(",".join(["1"] * (N + 6)))), f"has {N + 6} tiles, expected {N}"),
    "csv empty": (tmx(data=csv("")), f"has 0 tiles, expected {N}"),
    "csv letter": (tmx(data=csv("1,x" + ",0" * (N - 2))), "csv value #2 is not a 32-bit tile id"),
    "csv negative": (tmx(data=csv("-1" + ",0" * (N - 1))), "csv value #1 is not a 32-bit tile id"),
    "csv float": (tmx(data=csv("0,0,1.5" + ",0" * (N - 3))), "csv value #3 is not a 32-bit tile id"),
    "csv double comma": (tmx(data=csv("0,,1" + ",0" * (N - 3))), "csv value #2 is not a 32-bit tile id"),
    "csv over 32 bits": (tmx(data=csv("4294967296" + ",0" * (N - 1))), "data: tile #1 is not a 32-bit tile id"),
    "csv huge number": (tmx(data=csv("0," + "9" * 30 + ",0" * (N - 2))), "data: tile #2 is not a 32-bit"),
    "csv plus sign": (tmx(data=csv("+1" + ",0" * (N - 1))), "csv value #1 is not a 32-bit tile id"),
    "csv space inside": (tmx(data=csv("0,1 1" + ",0" * (N - 2))), "csv value #2 is not a 32-bit tile id"),
    "csv arabic digit": (tmx(data=csv("\u0661" + ",0" * (N - 1))), "csv value #1 is not a 32-bit tile id"),
    "xml tile bad gid": (tmx(data=("", '<tile gid="a"/>' * N)), "tile gid #1 is not a 32-bit tile id"),
    "bad base64": (tmx(data=('encoding="base64"', "!!!not base64!!!")), "invalid base64"),
    "base64 wrong length": (tmx(data=_b64_data(RAW[:-4])), f"has {4 * N - 4} bytes, expected {4 * N}"),
    "base64 odd length": (tmx(data=_b64_data(RAW + b"\x00")), f"has {4 * N + 1} bytes, expected {4 * N}"),
    "zlib corrupt": (tmx(data=_b64_data(b"\x78\x9c" + b"\xff" * 20, "zlib")), "corrupt zlib data"),
    "zlib truncated": (tmx(data=_b64_data(zlib.compress(RAW)[:-6], "zlib")), "zlib data is truncated"),
    "zlib wrong length": (tmx(data=_b64_data(zlib.compress(RAW[:8]), "zlib")), "has 8 bytes, expected"),
    "zlib bomb": (tmx(data=_b64_data(zlib.compress(bytes(10_000_000)), "zlib")), "decompresses to more than"),
    "gzip corrupt": (tmx(data=_b64_data(b"\x1f\x8b\x08\x00garbage-garbage", "gzip")), "corrupt gzip data"),
    "zstd compression": (tmx(data=_b64_data(RAW, "zstd")), "compression 'zstd' is not supported"),
    "unknown encoding": (tmx(data=('encoding="hex"', "00")), "unknown encoding 'hex'"),
    "compressed csv": (tmx(data=('encoding="csv" compression="zlib"', "0")), "needs base64 encoding"),
    "chunked data": (tmx(data=csv('<chunk x="0" y="0" width="6" height="5">0</chunk>')),
                     "chunked"),
    # objects
    "no spawn": (tmx(objects=""), "no object named 'spawn'"),
    "two spawns": (tmx(objects=SPAWN_POINT + SPAWN_POINT.replace('id="1"', 'id="2"')),
                   "2 objects are named 'spawn'"),
    "spawn outside": (tmx(objects='<object id="1" name="spawn" x="-16" y="40"><point/></object>'),
                      "outside the map"),
    "spawn below the map": (tmx(objects='<object id="1" name="spawn" x="24" y="200"><point/></object>'),
                            "outside the map"),
    "spawn in a wall": (tmx(objects=SPAWN_IN_WALL), "inside a solid tile"),
    "spawn rect centred in a wall": (tmx(objects='<object id="1" name="spawn" x="0" y="0" width="16" height="16"/>'),
                                     "inside a solid tile"),
    "bad object x": (tmx(objects='<object id="1" name="spawn" x="abc" y="40"/>'),
                     "object 'spawn' (id 1) attribute 'x' must be a finite number"),
    "infinite object y": (tmx(objects='<object id="1" name="spawn" x="24" y="inf"/>'),
                          "attribute 'y' must be a finite number"),
    "negative object size": (with_object('<object id="2" name="a" x="1" y="1" width="-3" height="2"/>'),
                             "object 'a' (id 2) has a negative size"),
    "rotated rect": (with_object('<object id="2" name="r" x="1" y="1" width="3" height="2" rotation="30"/>'),
                     "object 'r' (id 2) is rotated"),
    "template object": (with_object('<object id="2" template="crate.tx" x="1" y="1"/>'), "uses a template"),
    "bad polyline": (with_object('<object id="2" name="p" x="1" y="1"><polyline points="0,0 3"/></object>'),
                     "object 'p' (id 2): bad point '3'"),
    "empty polygon": (with_object('<object id="2" name="p" x="1" y="1"><polygon points=""/></object>'),
                      "has no points"),
    "bad int property": (with_spawn_property('<property name="n" type="int" value="1.5"/>'),
                         "property 'n': expected an integer"),
    "bad bool property": (with_spawn_property('<property name="b" type="bool" value="yes"/>'),
                          "property 'b': expected true or false"),
    "bad float property": (with_spawn_property('<property name="f" type="float" value="5o"/>'),
                           "property 'f': expected a number"),
    "unnamed property": (with_spawn_property('<property value="1"/>'), "a property has no name"),
}


@pytest.mark.parametrize("content, problem", list(MALFORMED.values()), ids=list(MALFORMED))
def test_malformed_maps_raise_level_error(tmp_path, content, problem):
    path = write(tmp_path, content, name="broken_map.tmx")
    with pytest.raises(LevelError) as info:
        load_level(path)
    err = info.value
    assert type(err) is LevelError and isinstance(err, ValueError)
    assert "broken_map.tmx" in str(err)
    assert problem in str(err), str(err)
    assert err.path == str(path) and problem in err.problem
    assert str(err) == f"{path}: {err.problem}"


def _load_counting(path, outcomes) -> None:
    """Load a mutated map: it loads, or fails with a LevelError that names the file and is not
    an internal error; count which."""
    try:
        load_level(path)
        outcomes["ok"] += 1
    except LevelError as err:
        assert "unexpected" not in str(err), str(err)
        assert str(path) in str(err)
        outcomes["error"] += 1


def test_mutated_maps_fail_only_with_specific_level_errors(tmp_path):
    # Random byte edits of valid maps: each either loads or raises a LevelError that names a
    # specific problem (never the loader's catch-all for unexpected exceptions).
    import random

    rng = random.Random(1234)
    bases = [tmx().encode(), tmx(encoding="base64", compression="zlib").encode(),
             (FIXTURES / "objects.tmx").read_bytes()]
    path = tmp_path / "fuzzed.tmx"
    outcomes = {"ok": 0, "error": 0}
    for _ in range(400):
        b = bytearray(rng.choice(bases))
        for _ in range(rng.randint(1, 3)):
            pos = rng.randrange(len(b))
            op = rng.random()
            if op < 0.4:
                b[pos] = rng.choice(b'0123456789,-.<>/"= xq\n\x00\xff')
            elif op < 0.7:
                del b[pos:pos + rng.randint(1, 8)]
            else:
                b[pos:pos] = rng.choice([b"1", b"-", b'"', b"<", b"99999999999", b' rotation="5"'])
        path.write_bytes(bytes(b))
        _load_counting(path, outcomes)
    assert outcomes["error"] > 100  # the mutations do break maps


def test_internal_failures_still_surface_as_level_error(tmp_path, monkeypatch):
    import rope_sim.core.tiled_map as tiled_map

    def boom(*args, **kwargs):
        raise RuntimeError("kaput")

    monkeypatch.setattr(tiled_map, "_tile_mask", boom)
    path = write(tmp_path, tmx())
    with pytest.raises(LevelError, match="unexpected RuntimeError while loading: kaput") as info:
        load_level(path)
    assert info.value.path == str(path)


def test_missing_file_and_directory(tmp_path):
    for path in (tmp_path / "nowhere.tmx", tmp_path):
        with pytest.raises(LevelError) as info:
            load_level(path)
        assert str(path) in str(info.value) and "cannot read the file" in str(info.value)


def test_not_a_path():
    with pytest.raises(LevelError, match="not a file path"):
        load_level(12.5)


def test_a_valid_map_loads_before_being_broken(tmp_path):
    # Guards the malformed cases: the unbroken template itself is a valid map.
    level = load_level(write(tmp_path, tmx()))
    assert level.spawn == (1.5, 1.5) and level.tile_count == int(((GIDS & 0x0FFFFFFF) != 0).sum())


# ----------------------------------------------------------------------------------------------
# Level.from_grid


def test_from_grid_rows_are_bottom_up():
    grid = np.zeros((3, 4), dtype=bool)
    grid[0, :] = True  # bottom row
    grid[2, 3] = True  # top-right tile
    obj = LevelObject("c", "crate", 1.0, 2.0, 0.5, 0.5, {}, ())
    level = Level.from_grid(grid, 0.5, (0.75, 0.75), objects=[obj], path="mem")
    assert (level.width, level.height, level.pixels_per_meter) == (2.0, 1.5, 50.0)
    assert level.blocks == (Block(0.0, 0.0, 2.0, 0.5), Block(1.5, 1.0, 2.0, 1.5))
    assert level.objects == (obj,) and level.tile_count == 5 and level.path == "mem"
    grid[1, 1] = True  # the level keeps its own copy
    assert not level.solid[1, 1]


@pytest.mark.parametrize("kwargs, problem", [
    ({"spawn": (0.75, 0.25)}, "inside a solid tile"),
    ({"spawn": (5.0, 0.75)}, "outside the map"),
    ({"spawn": (float("nan"), 0.75)}, "outside the map"),
    ({"spawn": "xy"}, "spawn must be an (x, y) pair"),
    ({"tile_size": 0.0}, "tile_size must be a finite number > 0"),
    ({"pixels_per_meter": -1.0}, "pixels_per_meter must be a finite number > 0"),
    ({"solid": np.zeros(4, dtype=bool)}, "must be 2-D"),
    ({"solid": np.zeros((0, 3), dtype=bool)}, "map is empty"),
    ({"solid": np.zeros((1, MAX_MAP_TILES + 1), dtype=bool)}, "limit is 4096x4096"),
])
def test_from_grid_rejects_bad_input(kwargs, problem):
    args = {"solid": [[True, True], [False, False]], "tile_size": 0.5, "spawn": (0.75, 0.75)}
    args.update(kwargs)
    with pytest.raises(LevelError) as info:
        Level.from_grid(**args)
    assert problem in str(info.value)


def test_spawn_on_a_surface_is_allowed_but_not_in_the_solid():
    grid = [[True, True, True], [False, False, False]]
    assert Level.from_grid(grid, 1.0, (1.5, 1.0)).spawn == (1.5, 1.0)  # on the floor's top edge
    with pytest.raises(LevelError, match="inside a solid tile"):
        Level.from_grid(grid, 1.0, (1.0, 0.5))  # on an edge between two solid tiles


# ----------------------------------------------------------------------------------------------
# merging


def test_merge_examples():
    empty = np.zeros((3, 3), dtype=bool)
    assert merge_tiles(empty) == []
    full = np.ones((3, 4), dtype=bool)
    assert merge_tiles(full) == [(0, 0, 4, 3)]
    # Horizontal first: the full bottom row is one strip even though a column stands on it.
    t = np.array([[1, 1, 1], [0, 1, 0], [0, 1, 0]], dtype=bool)
    assert merge_tiles(t) == [(0, 0, 3, 1), (1, 1, 2, 3)]
    # Identical runs in consecutive rows merge; a gap row splits them.
    g = np.array([[1, 1, 0], [1, 1, 0], [0, 0, 0], [1, 1, 0]], dtype=bool)
    assert merge_tiles(g) == [(0, 0, 2, 2), (0, 3, 2, 4)]
    with pytest.raises(ValueError):
        merge_tiles(np.zeros(3, dtype=bool))


@settings(max_examples=300, deadline=None)
@given(arrays(np.bool_, st.tuples(st.integers(1, 12), st.integers(1, 12))))
def test_merge_covers_exactly_without_overlap_or_seams(grid):
    rects = merge_tiles(grid)
    cover = rasterise(rects, grid.shape)
    assert cover.max(initial=0) <= 1
    np.testing.assert_array_equal(cover == 1, grid)
    # No seams: every maximal horizontal run of every row is the full width of exactly one rect.
    for row in range(grid.shape[0]):
        for c0, c1 in row_runs(grid[row]):
            owners = [r for r in rects if r[1] <= row < r[3] and r[0] <= c0 < r[2]]
            assert len(owners) == 1 and (owners[0][0], owners[0][2]) == (c0, c1)
    # Maximal vertically: two rects with the same columns never touch end to start.
    spans = {(r[0], r[2], r[1]) for r in rects}
    assert not any((c0, c1, r1) in spans for c0, r0, c1, r1 in rects)


@settings(max_examples=100, deadline=None)
@given(arrays(np.bool_, st.tuples(st.integers(1, 10), st.integers(1, 10))))
def test_level_blocks_and_tile_blocks_match_the_grid(grid):
    if grid.all():
        return  # no room for a spawn
    r, c = np.argwhere(~grid)[0]
    level = Level.from_grid(grid, 0.25, ((c + 0.5) * 0.25, (r + 0.5) * 0.25))
    assert_exact_cover(level)
    tiles = level.tile_blocks()
    assert len(tiles) == level.tile_count == int(grid.sum())
    assert len(level.blocks) <= len(tiles)


# ----------------------------------------------------------------------------------------------
# corners


def corner_set(grid, ts=1.0):
    grid = np.array(grid, dtype=bool)
    r, c = np.argwhere(~grid)[0]
    level = Level.from_grid(grid, ts, ((c + 0.5) * ts, (r + 0.5) * ts))
    return {tuple(p) for p in level.corners().tolist()}


def test_corners_of_simple_shapes():
    # Rows bottom-up; an empty cell somewhere hosts the spawn.
    assert corner_set([[1, 0], [0, 0]]) == {(0, 0), (1, 0), (0, 1), (1, 1)}
    assert corner_set([[1, 1, 0], [1, 1, 0]]) == {(0, 0), (2, 0), (0, 2), (2, 2)}
    # L of three cells: five convex corners; the concave one at (1, 1) is not listed.
    assert corner_set([[1, 1], [1, 0]]) == {(0, 0), (2, 0), (2, 1), (1, 2), (0, 2)}
    # Two cells touching diagonally: the shared vertex is a corner of both, listed once.
    assert corner_set([[1, 0], [0, 1]]) == {(0, 0), (1, 0), (0, 1), (1, 1), (2, 1), (1, 2), (2, 2)}
    # A ring: the inner hole's corners are concave, so only the outer four are listed.
    ring = [[1, 1, 1, 0], [1, 0, 1, 0], [1, 1, 1, 0]]
    assert corner_set(ring) == {(0, 0), (3, 0), (0, 3), (3, 3)}
    # Cells on the map edge: outside counts as empty, so the map's corner is a corner.
    assert (0.0, 0.0) in corner_set([[1, 0, 0], [0, 0, 0]])


def test_corners_empty_level_has_shape_k_by_2():
    level = Level.from_grid(np.zeros((2, 2), dtype=bool), 1.0, (1.0, 1.0))
    c = level.corners()
    assert c.shape == (0, 2) and c.dtype == np.float64


# ----------------------------------------------------------------------------------------------
# Tiled's JSON format (.tmj/.json) and infinite maps

import json  # noqa: E402
import xml.etree.ElementTree as ET  # noqa: E402

THIRD_PARTY = FIXTURES / "third_party"


def tmj(gids: np.ndarray = GIDS, *, encoding: str = "csv", compression: str = "", props=None,
        layers: list | None = None, objects: list | None = None, infinite: bool = False,
        map_fields: dict | None = None) -> str:
    """The JSON twin of :func:`tmx`: what Tiled writes for the same map."""
    rows, cols = gids.shape
    if encoding == "csv":
        data = [int(v) for v in gids.ravel()]
    else:
        blob = gids.astype("<u4").tobytes()
        blob = zlib.compress(blob) if compression == "zlib" else gzip.compress(blob) if compression == "gzip" else blob
        data = base64.b64encode(blob).decode()
    tile_layer = {"type": "tilelayer", "id": 1, "name": "terrain", "width": cols, "height": rows, "x": 0, "y": 0,
                  "opacity": 1, "visible": True, "data": data}
    if encoding != "csv":
        tile_layer.update(encoding="base64", compression=compression)
    spawn = {"id": 1, "name": "spawn", "type": "", "x": 24, "y": 56, "width": 0, "height": 0, "rotation": 0,
             "visible": True, "point": True}
    doc = {"type": "map", "version": "1.10", "tiledversion": "1.10.2", "orientation": "orthogonal",
           "renderorder": "right-down", "width": cols, "height": rows, "tilewidth": 16, "tileheight": 16,
           "infinite": infinite, "nextlayerid": 3, "nextobjectid": 2,
           "properties": props if props is not None else [{"name": "pixels_per_meter", "type": "float", "value": 16}],
           "tilesets": [{"firstgid": 1, "source": "black.tsj"}],
           "layers": (layers if layers is not None else [tile_layer]) +
                     [{"type": "objectgroup", "id": 2, "name": "objects", "opacity": 1, "visible": True,
                       "draworder": "topdown", "x": 0, "y": 0,
                       "objects": objects if objects is not None else [spawn]}]}
    doc.update(map_fields or {})
    return json.dumps(doc, indent=1)


def level_facts(level: Level) -> tuple:
    return (level.width, level.height, level.tile_size, level.blocks, level.spawn, level.objects)


@pytest.mark.parametrize("encoding, compression", [("csv", ""), ("base64", ""), ("base64", "zlib"), ("base64", "gzip")])
@pytest.mark.parametrize("suffix", [".tmj", ".json"])
def test_json_map_loads_like_its_tmx_twin(tmp_path, encoding, compression, suffix):
    twin = load_level(write(tmp_path, tmx()))
    level = load_level(write(tmp_path, tmj(encoding=encoding, compression=compression), name="map" + suffix))
    assert level_facts(level) == level_facts(twin)
    assert level.tile_count == int(((GIDS & 0x0FFFFFFF) != 0).sum())


def test_json_objects_and_properties_load_like_tmx(tmp_path):
    xml_objects = ('<object id="1" name="spawn" x="24" y="56"><point/></object>'
                   '<object id="2" name="box" type="crate" x="16" y="16" width="16" height="8">'
                   '<properties><property name="mass" type="float" value="2.5"/>'
                   '<property name="n" type="int" value="3"/><property name="on" type="bool" value="true"/>'
                   '<property name="note" value="hi"/></properties></object>'
                   '<object id="3" name="path" x="32" y="48"><polyline points="0,0 16,0 16,-16"/></object>'
                   '<object id="4" name="ring" class="zone" x="48" y="16" width="16" height="16"><ellipse/></object>')
    json_objects = [
        {"id": 1, "name": "spawn", "x": 24, "y": 56, "width": 0, "height": 0, "rotation": 0, "visible": True,
         "point": True},
        {"id": 2, "name": "box", "type": "crate", "x": 16, "y": 16, "width": 16, "height": 8, "rotation": 0,
         "visible": True, "properties": [{"name": "mass", "type": "float", "value": 2.5},
                                         {"name": "n", "type": "int", "value": 3},
                                         {"name": "on", "type": "bool", "value": True},
                                         {"name": "note", "type": "string", "value": "hi"}]},
        {"id": 3, "name": "path", "x": 32, "y": 48, "width": 0, "height": 0, "rotation": 0, "visible": True,
         "polyline": [{"x": 0, "y": 0}, {"x": 16, "y": 0}, {"x": 16, "y": -16}]},
        {"id": 4, "name": "ring", "class": "zone", "x": 48, "y": 16, "width": 16, "height": 16, "rotation": 0,
         "visible": True, "ellipse": True},
    ]
    twin = load_level(write(tmp_path, tmx(objects=xml_objects)))
    level = load_level(write(tmp_path, tmj(objects=json_objects), name="map.tmj"))
    assert level.objects == twin.objects and level.spawn == twin.spawn
    box = {o.name: o for o in level.objects}["box"]
    assert box.properties == {"mass": 2.5, "n": 3, "on": True, "note": "hi"} and type(box.properties["n"]) is int


def chunked_tmx(chunks: dict, objects: str, encoding: str = "csv") -> str:
    """An infinite map: ``chunks`` maps (x, y) in tiles to a top-down gid block."""
    parts = []
    for (x, y), block in chunks.items():
        h, w = block.shape
        attrs, text = encode(block, encoding, "zlib" if encoding == "base64" else None)
        parts.append(f'<chunk x="{x}" y="{y}" width="{w}" height="{h}">{text}</chunk>')
        data_attrs = attrs
    layer = (f' <layer id="1" name="terrain" width="32" height="32">\n'
             f'  <data {data_attrs}>{"".join(parts)}</data>\n </layer>\n')
    return tmx(map_attrs={"infinite": "1", "width": "30", "height": "20"}, layers=layer, objects=objects)


@pytest.mark.parametrize("encoding", ["csv", "base64"])
def test_infinite_map_is_its_chunks_bounding_box(tmp_path, encoding):
    rng = np.random.default_rng(3)
    whole = (rng.random((8, 12)) < 0.3).astype(np.uint32)  # an 8 x 12 map in two rows of 4 x 4 chunks
    whole[3, 5] = 0  # the spawn's cell
    chunks = {(-8 + 4 * i, -4 + 4 * j): whole[4 * j:4 * j + 4, 4 * i:4 * i + 4] for i in range(3) for j in range(2)}
    # Objects of an infinite map are in pixels from tile (0, 0); the map starts at tile (-8, -4).
    spawn = '<object id="1" name="spawn" x="-40" y="-8"><point/></object>'
    box = '<object id="2" name="box" type="crate" x="-128" y="-64" width="16" height="16"/>'
    level = load_level(write(tmp_path, chunked_tmx(chunks, spawn + box, encoding)))
    finite = load_level(write(tmp_path, tmx(whole, objects=spawn.replace('x="-40" y="-8"', 'x="88" y="56"')
                                                       + box.replace('x="-128" y="-64"', 'x="0" y="0"')),
                              name="finite.tmx"))
    assert level_facts(level) == level_facts(finite)
    np.testing.assert_array_equal(level.solid, (whole != 0)[::-1])


def test_infinite_map_with_an_empty_layer(tmp_path):
    # Tiled saves an infinite layer without tiles as a <data> element without chunks.
    block = np.zeros((4, 3), dtype=np.uint32)
    block[2:, :] = 1
    text = chunked_tmx({(0, 0): block}, '<object id="1" name="spawn" x="8" y="8"><point/></object>')
    text = text.replace(' <layer id="1"', ' <layer id="5" name="empty" width="0" height="0"><data encoding="csv"/>'
                                          '</layer>\n <layer id="1"')
    level = load_level(write(tmp_path, text))
    assert level.solid.shape == (4, 3) and level.tile_count == 6 and level.spawn == (0.5, 3.5)


def test_infinite_json_map_with_gaps_between_chunks(tmp_path):
    block = np.ones((2, 2), dtype=np.uint32)
    layer = {"type": "tilelayer", "id": 1, "name": "terrain", "width": 8, "height": 8, "startx": 0, "starty": 0,
             "opacity": 1, "visible": True,
             "chunks": [{"x": 0, "y": 4, "width": 2, "height": 2, "data": block.ravel().tolist()},
                        {"x": 6, "y": 0, "width": 2, "height": 2, "data": block.ravel().tolist()}]}
    spawn = [{"id": 1, "name": "spawn", "x": 40, "y": 40, "width": 0, "height": 0, "rotation": 0, "visible": True,
              "point": True}]
    level = load_level(write(tmp_path, tmj(layers=[layer], objects=spawn, infinite=True), name="inf.tmj"))
    assert level.solid.shape == (6, 8)  # columns 0..8, rows 0..6 of the chunks' box
    expected = np.zeros((6, 8), dtype=bool)
    expected[0:2, 0:2] = True  # chunk (0, 4): Tiled's rows 4-5 are our rows 1-0
    expected[4:6, 6:8] = True  # chunk (6, 0): the top right
    np.testing.assert_array_equal(level.solid, expected)
    assert level.spawn == (2.5, 6 - 2.5)


# ----------------------------------------------------------------------------------------------
# which tile layers collide: the boolean layer property 'solid'


def layered_tmx(flags: dict, group_flag: str | None = None) -> str:
    """Three tile layers, one distinct tile each (top-down row 1: columns 1, 2, 3); ``flags`` maps
    a layer name to the text of its 'solid' property ('true', 'false' or absent)."""
    def layer(i, name):
        g = np.zeros_like(GIDS)
        g[1, i] = 1
        prop = (f'<properties><property name="solid" type="bool" value="{flags[name]}"/></properties>'
                if name in flags else "")
        attrs, text = encode(g, "csv")
        return f' <layer id="{i}" name="{name}" width="6" height="5">{prop}<data {attrs}>{text}</data></layer>\n'
    inner = layer(1, "platforms") + layer(2, "coins")
    if group_flag is not None:
        inner = (f' <group id="9" name="deco"><properties><property name="solid" type="bool" '
                 f'value="{group_flag}"/></properties>{layer(3, "background")}</group>\n') + inner
    else:
        inner += layer(3, "background")
    spawn = '<object id="1" name="spawn" x="24" y="56"><point/></object>'
    return tmx(layers=inner, objects=spawn)


def solid_columns(level: Level) -> list:
    return sorted(int(c) for c in np.nonzero(level.solid[3])[0])  # Tiled's row 1 is our row 3


@pytest.mark.parametrize("flags, columns", [
    ({}, [1, 2, 3]),                                              # no property: every layer collides
    ({"coins": "false", "background": "false"}, [1]),             # opt out: all but solid = false
    ({"coins": "false"}, [1, 3]),
    ({"platforms": "true"}, [1]),                                 # opt in: exactly the solid = true layers
    ({"platforms": "true", "background": "true"}, [1, 3]),
    ({"platforms": "true", "coins": "false"}, [1]),               # with any true, false changes nothing
])
def test_solid_layer_property_chooses_the_colliding_layers(tmp_path, flags, columns):
    assert solid_columns(load_level(write(tmp_path, layered_tmx(flags)))) == columns


def test_solid_property_of_a_group_applies_to_its_layers(tmp_path):
    assert solid_columns(load_level(write(tmp_path, layered_tmx({}, group_flag="false")))) == [1, 2]
    assert solid_columns(load_level(write(tmp_path, layered_tmx({"background": "true"}, group_flag="false")))) == [3]


def test_solid_property_as_text_and_bad_values(tmp_path):
    text_false = layered_tmx({"coins": "false"}).replace('type="bool" value="false"', 'value="false"')
    assert solid_columns(load_level(write(tmp_path, text_false))) == [1, 3]
    bad = layered_tmx({"coins": "false"}).replace('type="bool" value="false"', 'type="int" value="0"')
    with pytest.raises(LevelError, match="layer 'coins' property 'solid' must be true or false"):
        load_level(write(tmp_path, bad))


def test_a_layer_that_does_not_collide_may_be_offset(tmp_path):
    shifted = layered_tmx({"background": "false"}).replace('name="background"', 'name="background" offsetx="3"')
    assert solid_columns(load_level(write(tmp_path, shifted))) == [1, 2]
    with pytest.raises(LevelError, match="layer 'background' has a pixel offset"):
        load_level(write(tmp_path, shifted.replace('value="false"', 'value="true"')))


def test_json_layers_take_the_solid_property_too(tmp_path):
    def layer(i, name, solid=None):
        g = np.zeros_like(GIDS)
        g[1, i] = 1
        la = {"type": "tilelayer", "id": i, "name": name, "width": 6, "height": 5, "opacity": 1, "visible": True,
              "data": g.ravel().tolist()}
        if solid is not None:
            la["properties"] = [{"name": "solid", "type": "bool", "value": solid}]
        return la
    doc = tmj(layers=[layer(1, "platforms"), layer(2, "coins", False), layer(3, "background", False)])
    assert solid_columns(load_level(write(tmp_path, doc, name="m.tmj"))) == [1]
    doc = tmj(layers=[layer(1, "platforms", True), layer(2, "coins"), layer(3, "background")])
    assert solid_columns(load_level(write(tmp_path, doc, name="m.tmj"))) == [1]


# ----------------------------------------------------------------------------------------------
# malformed JSON and infinite maps: LevelError naming the file and the field

MALFORMED_JSON = {
    "not json": ("{ nope", "not valid XML or JSON"),
    "a tileset": (json.dumps({"type": "tileset", "name": "t"}), "not a Tiled map"),
    "a list": ("[1, 2]", "not a Tiled map"),
    "missing width": (tmj(map_fields={"width": None}), "map field 'width' must be an integer"),
    "huge map": (tmj(map_fields={"width": MAX_MAP_TILES + 1}), "limit is 4096x4096"),
    "non-square tiles": (tmj(map_fields={"tileheight": 8}), "tiles must be square"),
    "isometric": (tmj(map_fields={"orientation": "isometric"}), "orientation 'isometric' is not supported"),
    "no pixels_per_meter": (tmj(props=[]), "map property 'pixels_per_meter' missing"),
    "bad int property": (tmj(props=[{"name": "pixels_per_meter", "type": "int", "value": 1.5}]),
                         "property 'pixels_per_meter': expected an integer"),
    "csv too short": (tmj(layers=[{"type": "tilelayer", "name": "terrain", "width": 6, "height": 5,
                                   "data": [0] * 29}]), "layer 'terrain' data has 29 tiles, expected 30"),
    "csv float": (tmj(layers=[{"type": "tilelayer", "name": "terrain", "width": 6, "height": 5,
                               "data": [0.5] + [0] * 29}]), "layer 'terrain' data: tile #1 is not a 32-bit tile id"),
    "csv negative": (tmj(layers=[{"type": "tilelayer", "name": "terrain", "width": 6, "height": 5,
                                  "data": [0, -3] + [0] * 28}]), "tile #2 is not a 32-bit tile id"),
    "csv string": (tmj(layers=[{"type": "tilelayer", "name": "terrain", "width": 6, "height": 5,
                                "data": "1,2,3"}]), "csv data must be a list of tile ids"),
    "zlib bomb": (tmj(layers=[{"type": "tilelayer", "name": "terrain", "width": 6, "height": 5,
                               "encoding": "base64", "compression": "zlib",
                               "data": base64.b64encode(zlib.compress(bytes(10_000_000))).decode()}]),
                  "layer 'terrain' data: zlib data decompresses to more than 120 bytes"),
    "zstd": (tmj(layers=[{"type": "tilelayer", "name": "terrain", "width": 6, "height": 5,
                          "encoding": "base64", "compression": "zstd", "data": "AAAA"}]),
             "compression 'zstd' is not supported"),
    "object x text": (tmj(objects=[{"id": 1, "name": "spawn", "x": "left", "y": 56, "point": True}]),
                      "object 'spawn' (id 1) field 'x' must be a finite number"),
    "object without points": (tmj(objects=[{"id": 1, "name": "spawn", "x": 24, "y": 56, "point": True},
                                           {"id": 2, "name": "p", "x": 1, "y": 1, "polygon": [{"x": 0}]}]),
                              "object 'p' (id 2) could not be read (KeyError"),
    "template": (tmj(objects=[{"id": 1, "name": "spawn", "x": 24, "y": 56, "point": True},
                              {"id": 2, "template": "crate.tj", "x": 1, "y": 1}]), "uses a template"),
    "infinite without chunks": (tmj(infinite=True), "layer 'terrain' of an infinite map has no \"chunks\" list"),
    "infinite huge chunk": (tmj(infinite=True, layers=[{"type": "tilelayer", "name": "terrain", "chunks": [
        {"x": 0, "y": 0, "width": 16, "height": 16, "data": [0] * 256},
        {"x": 5000, "y": 0, "width": 16, "height": 16, "data": [0] * 256}]}]),
        "infinite map (its chunks' bounding box) is 5016x16 tiles; the limit is 4096x4096"),
    "infinite chunk data short": (tmj(infinite=True, layers=[{"type": "tilelayer", "name": "terrain", "chunks": [
        {"x": 0, "y": 0, "width": 16, "height": 16, "data": [0] * 255}]}]),
        "layer 'terrain' chunk at (0, 0) has 255 tiles, expected 256"),
}


@pytest.mark.parametrize("content, problem", list(MALFORMED_JSON.values()), ids=list(MALFORMED_JSON))
def test_malformed_json_maps_raise_level_error(tmp_path, content, problem):
    path = write(tmp_path, content, name="broken_map.tmj")
    with pytest.raises(LevelError) as info:
        load_level(path)
    assert type(info.value) is LevelError and info.value.path == str(path)
    assert problem in info.value.problem, info.value.problem


def test_infinite_tmx_chunk_caps(tmp_path):
    far = {(0, 0): np.ones((4, 4), dtype=np.uint32), (MAX_MAP_TILES, 0): np.ones((4, 4), dtype=np.uint32)}
    with pytest.raises(LevelError, match="bounding box\\) is 4100x4 tiles; the limit"):
        load_level(write(tmp_path, chunked_tmx(far, SPAWN_POINT)))
    bomb = chunked_tmx({(0, 0): np.ones((4, 4), dtype=np.uint32)}, SPAWN_POINT, "base64")
    blob = base64.b64encode(zlib.compress(bytes(1_000_000))).decode()
    bomb = re.sub(r'(<chunk [^>]*>)[^<]*(</chunk>)', lambda m: m.group(1) + blob + m.group(2), bomb)
    with pytest.raises(LevelError, match="chunk at \\(0, 0\\): zlib data decompresses to more than 64 bytes"):
        load_level(write(tmp_path, bomb))


def test_file_size_is_checked_before_reading(tmp_path, monkeypatch):
    import rope_sim.core.tiled_limits as limits

    path = write(tmp_path, tmx())
    monkeypatch.setattr(limits, "MAX_FILE_BYTES", 100)
    with pytest.raises(LevelError, match="file is larger than"):
        load_level(path)


def test_the_library_sees_only_checked_data(tmp_path, monkeypatch):
    # A declared absurd size and a zlib bomb never reach pytiled-parser.
    import rope_sim.core.tiled_map as tiled_map

    calls = []
    monkeypatch.setattr(tiled_map, "_library", lambda *a: calls.append(a))
    for content in (MALFORMED["absurd map"][0], MALFORMED["zlib bomb"][0]):
        with pytest.raises(LevelError):
            load_level(write(tmp_path, content))
    assert calls == []


# ----------------------------------------------------------------------------------------------
# maps other people made in Tiled (tests/data/levels/third_party/README.md: sources, licences)


def tiles_of(layer: dict) -> np.ndarray:
    """A JSON layer's non-empty cells (top-down), decoded here independently of the loader."""
    raw = layer["data"]
    if isinstance(raw, str):
        blob = base64.b64decode(raw)
        blob = zlib.decompress(blob) if layer.get("compression") == "zlib" else blob
        raw = np.frombuffer(blob, dtype="<u4")
    return ((np.asarray(raw, dtype=np.int64) & 0x0FFFFFFF) != 0).reshape(layer["height"], layer["width"])


def make_json_level(doc: dict, ppm: float, spawn_px: tuple, solid: dict | None = None) -> str:
    """The steps a Tiled map needs to be a rope_sim level (docs/levels.md), on a JSON map."""
    doc = json.loads(json.dumps(doc))
    doc.setdefault("properties", []).append({"name": "pixels_per_meter", "type": "float", "value": ppm})
    for layer in doc["layers"]:
        if layer["name"] in (solid or {}):
            layer.setdefault("properties", []).append({"name": "solid", "type": "bool", "value": solid[layer["name"]]})
    doc["layers"].append({"type": "objectgroup", "name": "rope_sim", "opacity": 1, "visible": True,
                          "draworder": "topdown", "objects": [
                              {"id": 999, "name": "spawn", "x": spawn_px[0], "y": spawn_px[1], "width": 0,
                               "height": 0, "rotation": 0, "visible": True, "point": True}]})
    return json.dumps(doc)


def make_tmx_level(text: str, ppm: float, spawn_px: tuple, drop_offsets: bool = False,
                   solid: dict | None = None) -> str:
    """The same steps on a TMX map."""
    root = ET.fromstring(text)
    props = root.find("properties")
    if props is None:
        props = ET.Element("properties")
        root.insert(0, props)
    ET.SubElement(props, "property", name="pixels_per_meter", type="float", value=str(ppm))
    group = ET.SubElement(root, "objectgroup", id="99", name="rope_sim")
    spawn = ET.SubElement(group, "object", id="999", name="spawn", x=str(spawn_px[0]), y=str(spawn_px[1]))
    ET.SubElement(spawn, "point")
    for layer in root.iter("layer"):
        if layer.get("name") in (solid or {}):
            lprops = layer.find("properties")
            if lprops is None:
                lprops = ET.SubElement(layer, "properties")
            ET.SubElement(lprops, "property", name="solid", type="bool", value=str(solid[layer.get("name")]).lower())
    if drop_offsets:
        for layer in root.iter("layer"):
            layer.attrib.pop("offsetx", None)
            layer.attrib.pop("offsety", None)
    return ET.tostring(root, encoding="unicode")


ARCADE = THIRD_PARTY / "arcade"
PYTILED = THIRD_PARTY / "pytiled_parser"


@pytest.fixture(scope="module")
def arcade_platformer() -> dict:
    """Arcade's 'map2_level_1': a platformer with Platforms, Coins, Don't Touch, Foreground, Background."""
    return json.loads((ARCADE / "map2_level_1.json").read_text(encoding="utf-8"))


def test_published_maps_name_what_they_lack(tmp_path):
    for path in (ARCADE / "map2_level_1.json", ARCADE / "level_1.json", PYTILED / "infinite_map.tmx",
                 PYTILED / "infinite_map.json", PYTILED / "all_layer_types.tmx"):
        with pytest.raises(LevelError, match="map property 'pixels_per_meter' missing") as info:
            load_level(path)
        assert info.value.path == str(path)
    with pytest.raises(LevelError, match="map orientation 'hexagonal' is not supported"):
        load_level(PYTILED / "hexagonal.tmx")


def test_arcade_platformer_every_layer_collides_without_the_property(tmp_path, arcade_platformer):
    path = write(tmp_path, make_json_level(arcade_platformer, 128, (192, 1728)), name="level.json")
    level = load_level(path)
    union = np.logical_or.reduce([tiles_of(la) for la in arcade_platformer["layers"]])
    assert (level.width, level.height, level.tile_size) == (40.0, 17.0, 1.0)
    np.testing.assert_array_equal(level.solid, union[::-1])
    assert level.spawn == (1.5, 17 - 13.5)


def test_arcade_platformer_with_platforms_solid_collides_only_there(tmp_path, arcade_platformer):
    path = write(tmp_path, make_json_level(arcade_platformer, 128, (192, 1728), {"Platforms": True}), name="level.json")
    level = load_level(path)
    platforms = tiles_of(next(la for la in arcade_platformer["layers"] if la["name"] == "Platforms"))
    np.testing.assert_array_equal(level.solid, platforms[::-1])
    assert level.tile_count == 127  # the coins, hazards and scenery are not walls
    assert_exact_cover(level)
    # The same choice made the other way round: every decoration layer opts out.
    deco = {la["name"]: False for la in arcade_platformer["layers"] if la["name"] != "Platforms"}
    other = load_level(write(tmp_path, make_json_level(arcade_platformer, 128, (192, 1728), deco), name="b.json"))
    assert other.blocks == level.blocks


def test_arcade_platformer_plays(tmp_path, arcade_platformer):
    from rope_sim.core.world import World

    # Spawn on the floor under the platform of Tiled's row 9, columns 7-10 (1 m tiles).
    path = write(tmp_path, make_json_level(arcade_platformer, 128, (1088, 1728), {"Platforms": True}),
                 name="level.json")
    world = World(load_level(path), {"rope.type": "rigid"})
    world.step(30)
    world.set_input(0, 1)
    result = world.fire()
    assert result.ok and result.anchor[1] == pytest.approx(17 - 10, abs=0.05)  # the platform's underside
    world.step(120)
    assert np.isfinite([world.avatar.body.position.x, world.avatar.body.position.y]).all()


def test_arcade_map_with_an_external_tileset_needs_no_tileset_to_load(tmp_path):
    doc = json.loads((ARCADE / "level_1.json").read_text(encoding="utf-8"))
    assert doc["tilesets"] == [{"firstgid": 1, "source": "standard_tileset.json"}]
    text = make_json_level(doc, 128, (64, 64), {"Platforms": True})
    level = load_level(write(tmp_path, text, name="level_1.json"))  # tmp_path holds no tileset
    np.testing.assert_array_equal(level.solid, tiles_of(doc["layers"][0])[::-1])


@pytest.mark.parametrize("name", ["infinite_map.tmx", "infinite_map.json"])
def test_pytiled_parser_infinite_map(tmp_path, name):
    src = (PYTILED / name).read_text(encoding="utf-8")
    if name.endswith(".tmx"):
        text = make_tmx_level(src, 32, (16, 240))
        fixed = make_tmx_level(src, 32, (16, 240), drop_offsets=True)
    else:
        doc = json.loads(src)
        text = make_json_level(doc, 32, (16, 240))
        for layer in doc["layers"]:
            layer.pop("offsetx"), layer.pop("offsety")
        fixed = make_json_level(doc, 32, (16, 240))
    # Its one tile layer is drawn 163 px off the grid: as a wall it must be put on the grid first.
    with pytest.raises(LevelError, match="layer 'Tile Layer 1' has a pixel offset \\(163.089"):
        load_level(write(tmp_path, text, name=name))
    level = load_level(write(tmp_path, fixed, name=name))
    expected = np.zeros((8, 8), dtype=bool)
    expected[:6, :] = True  # two 4 x 8 chunks, their top six rows full
    np.testing.assert_array_equal(level.solid, expected[::-1])
    assert (level.width, level.height, level.spawn) == (8.0, 8.0, (0.5, 0.5))


def test_pytiled_parser_map_with_groups_image_layers_and_an_external_tsx(tmp_path):
    src = (PYTILED / "all_layer_types.tmx").read_text(encoding="utf-8")
    # Its one tile layer fills the map (no room for a spawn) and is offset: here it is scenery.
    with pytest.raises(LevelError, match="spawn .* is inside a solid tile"):
        load_level(write(tmp_path, make_tmx_level(src, 32, (16, 184), drop_offsets=True)))
    level = load_level(write(tmp_path, make_tmx_level(src, 32, (16, 184), solid={"Tile Layer 1": False})))
    assert level.tile_count == 0 and level.blocks == () and (level.width, level.height) == (8.0, 6.0)
    (rect,) = level.objects  # the unnamed rectangle inside 'Group 1': decoration, kept
    assert (rect.shape, rect.type, rect.name) == ("rect", "", "")


def test_mutated_json_maps_fail_only_with_specific_level_errors(tmp_path):
    # Random edits of valid JSON maps (values replaced by other JSON types, keys dropped): each
    # loads or raises a LevelError naming the problem, never the catch-all for unexpected errors.
    import random

    rng = random.Random(99)
    chunk_layer = {"type": "tilelayer", "name": "terrain", "opacity": 1, "visible": True, "chunks": [
        {"x": 0, "y": 0, "width": 6, "height": 5, "data": [int(v) for v in GIDS.ravel()]}]}
    bases = [json.loads(tmj()), json.loads(tmj(encoding="base64", compression="zlib")),
             json.loads(tmj(infinite=True, layers=[chunk_layer])),
             json.loads((ARCADE / "level_1.json").read_text(encoding="utf-8"))]
    junk = [None, True, -1, 0, 1.5, 1e300, "", "x", [], {}, [1, 2], {"a": 1}, 2 ** 40]

    def nodes(value, out):
        if isinstance(value, dict):
            out.append(value)
            for v in value.values():
                nodes(v, out)
        elif isinstance(value, list):
            out.append(value)
            for v in value:
                nodes(v, out)
        return out

    path = tmp_path / "fuzzed.tmj"
    outcomes = {"ok": 0, "error": 0}
    for _ in range(400):
        doc = json.loads(json.dumps(rng.choice(bases)))
        for _ in range(rng.randint(1, 3)):
            node = rng.choice(nodes(doc, []))
            if isinstance(node, dict) and node:
                key = rng.choice(list(node))
                if rng.random() < 0.3:
                    del node[key]
                else:
                    node[key] = json.loads(json.dumps(rng.choice(junk)))
            elif isinstance(node, list) and node:
                node[rng.randrange(len(node))] = json.loads(json.dumps(rng.choice(junk)))
        path.write_text(json.dumps(doc), encoding="utf-8")
        _load_counting(path, outcomes)
    assert outcomes["error"] > 100


def test_a_broken_scenery_layer_is_still_a_broken_map(tmp_path):
    text = layered_tmx({"coins": "false"})
    broken = re.sub(r'(name="coins".*?<data encoding="csv">)([^<]*)', lambda m: m.group(1) + "1,2,3", text, flags=re.S)
    with pytest.raises(LevelError, match="layer 'coins' data has 3 tiles, expected 30"):
        load_level(write(tmp_path, broken))


def test_the_core_reads_maps_without_ros_rerun_or_a_graphics_library():
    import subprocess
    import sys

    code = ("import sys; from rope_sim.core.level import load_level; "
            f"load_level({str(DEFAULT)!r}); "
            "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rerun', 'pygame', 'pyglet', 'arcade')]; "
            "print(bad); sys.exit(1 if bad else 0)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
