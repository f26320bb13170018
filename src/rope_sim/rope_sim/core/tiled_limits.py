"""Our limits in front of the Tiled parser: file size, map size, decompressed bytes, the header.

pytiled-parser reads whatever it is given (a map declaring a billion tiles, a zlib bomb), so
every map is first read here: the file is size-checked, parsed as XML or JSON, its header
checked (orientation, square tiles, size against :data:`MAX_MAP_TILES`) and every compressed
tile block inflated with a bounded output. Only then are its layers handed to the library.

A few gaps of the library are closed here too, on our copy of the document: Tiled's deprecated
XML tile encoding becomes CSV, a lone ``offsetx``/``offsety`` gets its partner (Tiled writes
each only when non-zero) and keys Tiled always writes get their defaults.
"""
from __future__ import annotations

import base64
import binascii
import json
import re
import xml.etree.ElementTree as ET
import zlib
from dataclasses import dataclass

from .level import MAX_MAP_TILES, LevelError, check_size

__all__ = ["MAX_FILE_BYTES", "MAX_TOTAL_TILES", "Document", "read_document", "check_tile_data"]

#: Largest map file read at all (bytes); checked before the file is read into memory.
MAX_FILE_BYTES = 128 * 1024 * 1024
#: Most tile cells all tile layers may hold together (one full-size layer): the library keeps
#: each cell as a Python int, so this bounds its memory.
MAX_TOTAL_TILES = MAX_MAP_TILES * MAX_MAP_TILES

_NOT_CSV = re.compile(r"[^0-9,\s]")
_BAD_CSV_TOKEN = re.compile(r"(^|,)\s*(,|$)|[0-9]\s+[0-9]")  # an empty token, or spaces inside one
_DIGITS = re.compile(r"[0-9]+")
_INT = re.compile(r"[+-]?[0-9]+")


@dataclass
class Document:
    """A size-checked map document: ``root`` is an XML element (TMX) or a dict (JSON)."""

    path: str
    fmt: str  # "tmx" or "json"
    root: object
    tile_px: int  # tiles are square: width == height in pixels
    cols: int = 0  # map size in tiles (for infinite maps: the chunks' bounding box)
    rows: int = 0
    col0: int = 0  # tile coordinates of the map's top-left cell (non-zero for infinite maps)
    row0: int = 0
    infinite: bool = False


def read_document(path: str) -> Document:
    """Read and check a map file; LevelError naming the file and the field for any problem."""
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise LevelError(path, f"cannot read the file ({exc.strerror or exc})") from None
    if len(raw) > MAX_FILE_BYTES:
        raise LevelError(path, f"file is larger than {MAX_FILE_BYTES // (1024 * 1024)} MiB")
    try:
        text = raw.decode("utf-8-sig")  # Tiled writes UTF-8; tolerate a byte-order mark
    except UnicodeDecodeError as exc:
        raise LevelError(path, f"not UTF-8 text (bad byte at offset {exc.start})") from None
    if path.lower().endswith(".tmx") or text.lstrip().startswith("<"):
        return _read_tmx(path, text)
    return _read_json(path, text)


# --------------------------------------------------------------------------------------------
# TMX


def _read_tmx(path: str, text: str) -> Document:
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise LevelError(path, f"not valid XML ({exc})") from None
    if root.tag != "map":
        raise LevelError(path, f"no <map> element (the root element is <{root.tag}>)")
    doc = _header(path, "tmx", root, lambda key: _xml_int(path, root.attrib, key, "map"),
                  root.get("orientation", "orthogonal"), root.get("infinite", "0") not in ("0", "", "false"))
    for elem in root.iter():
        if elem.tag in ("layer", "objectgroup", "group", "imagelayer"):
            _pair_offsets(elem.attrib)
    _check_blocks(doc, [b for layer in root.iter("layer") for b in _tmx_blocks(doc, layer)])
    return doc


def _tmx_blocks(doc: Document, layer: ET.Element) -> list:
    """The tile blocks of one TMX layer: its <data>, or its chunks in an infinite map."""
    path, where = doc.path, f"layer '{layer.get('name', '')}'"
    data = layer.find("data")
    if data is None:
        raise LevelError(path, f"{where} has no <data> element")
    enc, comp = data.get("encoding"), data.get("compression") or None
    chunks = data.findall("chunk")
    if chunks and not doc.infinite:
        raise LevelError(path, f"{where} data is chunked, but the map is not infinite")
    if not doc.infinite:
        w = _xml_int(path, layer.attrib, "width", where, doc.cols)
        h = _xml_int(path, layer.attrib, "height", where, doc.rows)
        if (w, h) != (doc.cols, doc.rows):
            raise LevelError(path, f"{where} is {w}x{h} tiles but the map is {doc.cols}x{doc.rows}")
        layer.set("width", str(w))
        layer.set("height", str(h))
        return [_Block(data, None, None, w, h, f"{where} data", enc, comp)]
    if not chunks and (data.text or "").strip():
        raise LevelError(path, f"{where} of an infinite map has data outside chunks")
    layer.set("width", layer.get("width", "0"))
    layer.set("height", layer.get("height", "0"))
    blocks = []
    for ch in chunks:
        cw = f"{where} chunk at ({ch.get('x')}, {ch.get('y')})"
        x, y = _xml_int(path, ch.attrib, "x", cw), _xml_int(path, ch.attrib, "y", cw)
        blocks.append(_Block(ch, x, y, _xml_int(path, ch.attrib, "width", cw),
                             _xml_int(path, ch.attrib, "height", cw), cw, enc, comp))
    return blocks


def _tmx_tiles(path: str, elem: ET.Element, encoding, compression, n: int, where: str) -> None:
    """Check one <data> or <chunk> and rewrite what the library cannot read (XML tiles)."""
    if encoding != "base64" and compression is not None:
        raise LevelError(path, f"{where}: compression '{compression}' needs base64 encoding, "
                               f"got encoding '{encoding or 'xml'}'")
    if encoding is None:  # Tiled's deprecated XML format: one <tile gid=".."/> per cell
        gids = [t.get("gid", "0") for t in elem.findall("tile")]
        for i, gid in enumerate(gids):
            if not _DIGITS.fullmatch(gid.strip()):
                raise LevelError(path, f"{where}: tile gid #{i + 1} is not a 32-bit tile id: {gid[:20]!r}")
        for t in elem.findall("tile"):
            elem.remove(t)
        elem.text = ",".join(gids)
        elem.set("encoding", "csv")
        _check_csv(path, elem.text, n, where)
    elif encoding == "csv":
        text = (elem.text or "").rstrip()
        text = text[:-1] if text.endswith(",") else text  # tolerate one trailing comma
        _check_csv(path, text, n, where)
        elem.text = text
    elif encoding == "base64":
        check_tile_data(path, elem.text or "", compression, n, where)
    else:
        raise LevelError(path, f"{where}: unknown encoding '{encoding}' (use csv or base64)")


def _check_csv(path: str, text: str, n: int, where: str) -> None:
    """Only digits between the commas: the library's int() would also take '+1', '1_0' or '١'."""
    if not text.strip():
        raise LevelError(path, f"{where} has 0 tiles, expected {n}")
    if _NOT_CSV.search(text) or _BAD_CSV_TOKEN.search(text):
        for i, tok in enumerate(text.split(",")):
            if not _DIGITS.fullmatch(tok.strip()):
                raise LevelError(path, f"{where}: csv value #{i + 1} is not a 32-bit tile id: {tok.strip()[:20]!r}")


def _xml_int(path: str, attrs, key: str, where: str, default: int | None = None) -> int:
    raw = attrs.get(key)
    if raw is None:
        if default is None:
            raise LevelError(path, f"{where} attribute '{key}' missing")
        return default
    if not _INT.fullmatch(raw.strip()):
        raise LevelError(path, f"{where} attribute '{key}' must be an integer, got {raw[:30]!r}")
    return int(raw)


def _pair_offsets(attrs) -> None:
    if "offsetx" in attrs or "offsety" in attrs:
        attrs.setdefault("offsetx", "0")
        attrs.setdefault("offsety", "0")


# --------------------------------------------------------------------------------------------
# JSON (.tmj / .json)


def _read_json(path: str, text: str) -> Document:
    try:
        root = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise LevelError(path, f"not valid XML or JSON ({exc})") from None
    if not isinstance(root, dict) or root.get("type", "map") != "map" or "layers" not in root:
        kind = root.get("type") if isinstance(root, dict) else type(root).__name__
        raise LevelError(path, f"not a Tiled map (JSON with \"type\": \"map\" and \"layers\"; got {kind!r})")
    doc = _header(path, "json", root, lambda key: _json_int(path, root, key, "map"),
                  root.get("orientation", "orthogonal"), root.get("infinite", False) is True)
    layers = list(_json_layers(path, root))
    for layer in layers:
        _json_defaults(layer)
    _check_blocks(doc, [b for layer in layers if layer.get("type") == "tilelayer" for b in _json_blocks(doc, layer)])
    return doc


def _json_blocks(doc: Document, layer: dict) -> list:
    """The tile blocks of one JSON layer: the layer itself, or its chunks in an infinite map."""
    path, where = doc.path, f"layer '{layer['name']}'"
    enc = layer.get("encoding", "csv")
    if enc not in ("csv", "base64"):
        raise LevelError(path, f"{where}: unknown encoding '{enc}' (use csv or base64)")
    if enc == "base64":
        layer.setdefault("compression", "")
    comp = layer.get("compression") or None
    if not doc.infinite:
        w, h = _json_int(path, layer, "width", where, doc.cols), _json_int(path, layer, "height", where, doc.rows)
        if (w, h) != (doc.cols, doc.rows):
            raise LevelError(path, f"{where} is {w}x{h} tiles but the map is {doc.cols}x{doc.rows}")
        layer["width"], layer["height"] = w, h
        if "data" not in layer:
            raise LevelError(path, f"{where} has no \"data\"")
        return [_Block(layer, None, None, w, h, f"{where} data", enc, comp)]
    chunks = layer.get("chunks")
    if not isinstance(chunks, list) or not all(isinstance(ch, dict) for ch in chunks):
        raise LevelError(path, f"{where} of an infinite map has no \"chunks\" list")
    blocks = []
    for ch in chunks:
        cw = f"{where} chunk at ({ch.get('x')}, {ch.get('y')})"
        blocks.append(_Block(ch, _json_int(path, ch, "x", cw), _json_int(path, ch, "y", cw),
                             _json_int(path, ch, "width", cw), _json_int(path, ch, "height", cw), cw, enc, comp))
    return blocks


def _json_tiles(path: str, block: "_Block") -> None:
    data = block.holder.get("data")
    if block.encoding == "base64":
        if not isinstance(data, str):
            raise LevelError(path, f"{block.where}: base64 data must be a string")
        check_tile_data(path, data, block.compression, block.w * block.h, block.where)
    elif not isinstance(data, list):
        raise LevelError(path, f"{block.where}: csv data must be a list of tile ids")


def _json_layers(path: str, parent: dict, depth: int = 0):
    """Every layer dict, groups descended into, in document order."""
    if depth > 64:
        raise LevelError(path, "group layers nested more than 64 deep")
    layers = parent.get("layers", [])
    if not isinstance(layers, list) or not all(isinstance(la, dict) for la in layers):
        raise LevelError(path, "\"layers\" must be a list of layer objects")
    for layer in layers:
        yield layer
        if layer.get("type") == "group":
            yield from _json_layers(path, layer, depth + 1)


def _json_defaults(layer: dict) -> None:
    """Keys Tiled always writes and the library requires."""
    layer.setdefault("name", "")
    layer.setdefault("opacity", 1.0)
    layer.setdefault("visible", True)
    if layer.get("type") == "objectgroup":
        layer.setdefault("draworder", "topdown")
        layer.setdefault("objects", [])
    if "offsetx" in layer or "offsety" in layer:
        layer.setdefault("offsetx", 0.0)
        layer.setdefault("offsety", 0.0)


def _json_int(path: str, obj: dict, key: str, where: str, default: int | None = None) -> int:
    if key not in obj:
        if default is None:
            raise LevelError(path, f"{where} field '{key}' missing")
        return default
    value = obj[key]
    if isinstance(value, bool) or not isinstance(value, int):
        raise LevelError(path, f"{where} field '{key}' must be an integer, got {str(value)[:30]!r}")
    return value


# --------------------------------------------------------------------------------------------
# shared checks


@dataclass
class _Block:
    """One block of tile data: a finite layer's data (x, y None) or a chunk of an infinite map."""

    holder: object  # the element or dict holding the data
    x: int | None
    y: int | None
    w: int
    h: int
    where: str
    encoding: str | None
    compression: str | None


def _header(path: str, fmt: str, root, get_int, orientation, infinite: bool) -> Document:
    """The map's orientation, tile size and (for a fixed-size map) its size, checked."""
    if orientation != "orthogonal":
        raise LevelError(path, f"map orientation '{orientation}' is not supported (only orthogonal; "
                               f"isometric, staggered and hexagonal maps have no square grid)")
    doc = Document(path, fmt, root, _tile_px(path, get_int("tilewidth"), get_int("tileheight")), infinite=infinite)
    if not infinite:
        doc.cols, doc.rows = get_int("width"), get_int("height")
        check_size(path, doc.cols, doc.rows)
    return doc


def _check_blocks(doc: Document, blocks: list) -> None:
    """Sizes and tile data of every block, before any is decoded by the library."""
    total = 0
    for block in blocks:
        if block.x is not None:
            check_size(doc.path, block.w, block.h, what=block.where)
        total += block.w * block.h
        if total > MAX_TOTAL_TILES:
            raise LevelError(doc.path, f"the tile layers hold more than {MAX_TOTAL_TILES} cells together "
                                       f"(the limit is one {MAX_MAP_TILES}x{MAX_MAP_TILES} layer)")
        if doc.fmt == "tmx":
            _tmx_tiles(doc.path, block.holder, block.encoding, block.compression, block.w * block.h, block.where)
        else:
            _json_tiles(doc.path, block)
    if doc.infinite:
        _infinite_extent(doc, [(b.x, b.y, b.x + b.w, b.y + b.h) for b in blocks])


def _tile_px(path: str, tile_w: int, tile_h: int) -> int:
    if tile_w < 1 or tile_h < 1:
        raise LevelError(path, f"map tile size must be positive, got {tile_w}x{tile_h} px")
    if tile_w != tile_h:
        raise LevelError(path, f"tiles must be square, got tilewidth {tile_w} != tileheight {tile_h}")
    return tile_w


def _infinite_extent(doc: Document, boxes: list) -> None:
    """An infinite map's size: the bounding box of its chunks."""
    if not boxes:
        raise LevelError(doc.path, "infinite map is empty (no tile layer has a chunk)")
    doc.col0, doc.row0 = min(b[0] for b in boxes), min(b[1] for b in boxes)
    doc.cols = max(b[2] for b in boxes) - doc.col0
    doc.rows = max(b[3] for b in boxes) - doc.row0
    check_size(doc.path, doc.cols, doc.rows, what="infinite map (its chunks' bounding box)")


def check_tile_data(path: str, text: str, compression, n: int, where: str) -> None:
    """Base64 (and zlib/gzip) tile data must decode to exactly ``n`` 4-byte gids.

    The output of inflating is bounded, so a decompression bomb costs at most 4n + 1 bytes
    before it is refused.
    """
    try:
        blob = base64.b64decode("".join(text.split()), validate=True)
    except (binascii.Error, ValueError) as exc:
        raise LevelError(path, f"{where}: invalid base64 ({exc})") from None
    if compression in ("zlib", "gzip"):
        blob = _inflate(path, blob, 4 * n, where, compression)
    elif compression is not None:
        raise LevelError(path, f"{where}: compression '{compression}' is not supported (use zlib, gzip or none)")
    if len(blob) != 4 * n:
        raise LevelError(path, f"{where} has {len(blob)} bytes, expected {4 * n} ({n} tiles x 4 bytes)")


def _inflate(path: str, blob: bytes, limit: int, where: str, compression: str) -> bytes:
    # wbits 32+15 auto-detects a zlib or gzip header (some exporters mislabel one as the other).
    dec = zlib.decompressobj(32 + zlib.MAX_WBITS)
    try:
        out = dec.decompress(blob, limit + 1)
    except zlib.error as exc:
        raise LevelError(path, f"{where}: corrupt {compression} data ({exc})") from None
    if len(out) > limit:
        raise LevelError(path, f"{where}: {compression} data decompresses to more than {limit} bytes "
                               f"({limit // 4} tiles x 4 bytes expected)")
    if not dec.eof:
        raise LevelError(path, f"{where}: {compression} data is truncated")
    return out
