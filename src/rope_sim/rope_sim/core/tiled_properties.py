"""Tiled custom properties with their declared types, from a TMX element or a JSON list.

pytiled-parser reads properties leniently (an int property "1.5" becomes 2, a bool "yes"
becomes False, class properties are dropped), so properties are read here, strictly: int,
object (an object id) -> int; float -> float; bool -> bool; class -> a nested dict; string,
color, file and any newer type -> the text. A bad value is a LevelError naming the property.
"""
from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET

from .level import LevelError

__all__ = ["tmx_properties", "json_properties"]

_INT = re.compile(r"[+-]?[0-9]+")
_MAX_DEPTH = 32


def tmx_properties(path: str, elem: ET.Element, where: str, depth: int = 0) -> dict:
    """Custom properties of a TMX element (its <properties> child)."""
    out: dict = {}
    container = elem.find("properties")
    if container is None:
        return out
    for prop in container.findall("property"):
        name = prop.get("name")
        if name is None:
            raise LevelError(path, f"{where}: a property has no name")
        ptype = prop.get("type", "string")
        what = f"{where} property '{name}'"
        if ptype == "class":
            if depth > _MAX_DEPTH:
                raise LevelError(path, f"{what}: class properties nested too deep")
            out[name] = tmx_properties(path, prop, what, depth + 1)
            continue
        raw = prop.get("value")
        if raw is None:
            raw = prop.text or ""  # multi-line strings are stored as element text
        out[name] = _typed(path, what, ptype, raw)
    return out


def json_properties(path: str, holder: dict, where: str) -> dict:
    """Custom properties of a JSON map, layer or object (its "properties" list)."""
    raw_list = holder.get("properties", [])
    if isinstance(raw_list, dict):  # very old Tiled JSON: a plain name -> value mapping
        raw_list = [{"name": k, "type": _json_type(v), "value": v} for k, v in raw_list.items()]
    if not isinstance(raw_list, list):
        raise LevelError(path, f"{where}: \"properties\" must be a list")
    out: dict = {}
    for prop in raw_list:
        if not isinstance(prop, dict) or not isinstance(prop.get("name"), str):
            raise LevelError(path, f"{where}: a property has no name")
        name, ptype = prop["name"], prop.get("type", "string")
        what = f"{where} property '{name}'"
        value = prop.get("value", "")
        if ptype == "class":
            if not isinstance(value, dict):
                raise LevelError(path, f"{what}: a class property's value must be an object")
            out[name] = value
        elif isinstance(value, str):
            out[name] = _typed(path, what, ptype, value)
        else:
            out[name] = _json_typed(path, what, ptype, value)
    return out


def _typed(path: str, what: str, ptype: str, raw: str):
    """A property value written as text (every TMX value; JSON strings)."""
    if ptype in ("int", "object"):  # an object property holds the target's object id
        if not _INT.fullmatch(raw.strip()):
            raise LevelError(path, f"{what}: expected an integer, got {raw[:30]!r}")
        return int(raw)
    if ptype == "float":
        try:
            return float(raw)
        except ValueError:
            raise LevelError(path, f"{what}: expected a number, got {raw[:30]!r}") from None
    if ptype == "bool":
        if raw not in ("true", "false"):
            raise LevelError(path, f"{what}: expected true or false, got {raw[:30]!r}")
        return raw == "true"
    return raw  # string, color, file and any newer type: keep the text


def _json_typed(path: str, what: str, ptype: str, value):
    """A property value given as a JSON number or bool."""
    if ptype in ("int", "object"):
        if (isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value)
                or value != int(value)):
            raise LevelError(path, f"{what}: expected an integer, got {value!r}")
        return int(value)
    if ptype == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise LevelError(path, f"{what}: expected a number, got {value!r}")
        return float(value)
    if ptype == "bool":
        if not isinstance(value, bool):
            raise LevelError(path, f"{what}: expected true or false, got {value!r}")
        return value
    raise LevelError(path, f"{what}: a {ptype} property holds text, got {value!r}")


def _json_type(value) -> str:
    return "bool" if isinstance(value, bool) else "int" if isinstance(value, int) else \
        "float" if isinstance(value, float) else "string"
