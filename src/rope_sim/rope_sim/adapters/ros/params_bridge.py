"""ROS parameters from the parameter table (``rope_sim.core.params.PARAMS``).

Each node declares the table rows it owns (``spec.node``) with a ParameterDescriptor built from
the row: the description carries the unit, the range or choices and when a change applies; a
numeric range becomes a ``FloatingPointRange`` (step 0.0: any value) or an ``IntegerRange``
(step 1), so ``ros2 param describe`` shows the same limits the core enforces.

Validation of a set is done by :class:`ParamGuard`: every value through ``params.check_value``,
then ``params.check_cross`` on the node's values merged with the update. A rejected set changes
nothing and answers ``SetParametersResult(successful=False, reason=...)``.

:func:`yaml_text` renders ``config/rope_sim.yaml`` (the defaults of every row under per-node
``ros__parameters`` keys); ``python -m rope_sim.adapters.ros.params_bridge --write PATH``
regenerates it, and a test checks the committed file against the table.
"""
from __future__ import annotations

import argparse
import sys
from typing import Any, Callable, Iterable, Mapping

from rope_sim.core import params as P

__all__ = [
    "NODE_NAMES",
    "SIM_NODES",
    "specs_for",
    "descriptor_for",
    "describe_text",
    "coerce_for_ros",
    "ParamGuard",
    "declare_from_table",
    "yaml_text",
    "main",
]

NODE_NAMES = ("world", "rope", "teleop_keyboard")
SIM_NODES = ("world", "rope")  # the nodes of the ``sim`` process

_APPLIES_TEXT = {
    "live": "live (next step, also on the rope that exists now)",
    "next_rope": "next rope fired",
    "reset": "on reset",
}


def specs_for(node: str) -> tuple[P.ParamSpec, ...]:
    """The table rows owned by ``node`` (one of NODE_NAMES), in table order."""
    if node not in NODE_NAMES:
        raise ValueError(f"unknown node {node!r}; expected one of {', '.join(NODE_NAMES)}")
    return tuple(p for p in P.PARAMS if p.node == node)


def applies_text(spec: P.ParamSpec) -> str:
    if spec.name == "level":
        return "on set: reloads the level (a reset); rejected if the file does not load"
    if spec.name.startswith("record."):
        return "at start of sim"
    return _APPLIES_TEXT.get(spec.applies, spec.applies)


def describe_text(spec: P.ParamSpec) -> str:
    """The descriptor's description: the table text plus unit, range and when it applies."""
    parts = [spec.description]
    if spec.unit:
        parts.append(f"Unit: {spec.unit}.")
    if spec.choices:
        parts.append(f"One of: {', '.join(spec.choices)}.")
    elif spec.min is not None and spec.max is not None:
        parts.append(f"Range: {P._fmt(spec.min)} to {P._fmt(spec.max)}.")
    parts.append(f"Applies: {applies_text(spec)}.")
    return " ".join(parts)


def _ros_type(spec: P.ParamSpec):
    from rcl_interfaces.msg import ParameterType

    return {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
            str: ParameterType.PARAMETER_STRING, bool: ParameterType.PARAMETER_BOOL}[spec.type]


def descriptor_for(spec: P.ParamSpec):
    """A ParameterDescriptor for one table row (read_only False, static typing)."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    d = ParameterDescriptor(name=spec.name, type=_ros_type(spec), description=describe_text(spec),
                            read_only=False)
    if spec.choices:
        d.additional_constraints = "one of: " + ", ".join(spec.choices)
    if spec.min is not None and spec.max is not None:
        if spec.type is float:
            d.floating_point_range = [FloatingPointRange(from_value=float(spec.min), to_value=float(spec.max),
                                                         step=0.0)]
        elif spec.type is int:
            d.integer_range = [IntegerRange(from_value=int(spec.min), to_value=int(spec.max), step=1)]
    return d


def coerce_for_ros(spec: P.ParamSpec, value: Any) -> Any:
    """The value as the declared ROS type where that is lossless (5 -> 5.0 for a double, 3.0 -> 3
    for an integer), so ``ros2 param set /world gravity 5`` and ``gravity: 5`` in a YAML file work.
    Anything else is returned unchanged (and then rejected with a reason)."""
    if spec.type is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if spec.type is int and isinstance(value, float) and value.is_integer():
        return int(value)
    return value


class ParamGuard:
    """Validates parameter sets of one node against the table; all or nothing.

    ``current()`` returns the node's current values (name -> value). ``apply(updates)`` is called
    with the checked, coerced updates once every check passed; it may raise ``ParamError`` (or
    ``ValueError``) to reject, and must then have changed nothing.
    """

    def __init__(self, node_name: str, current: Callable[[], Mapping[str, Any]],
                 apply: Callable[[dict], None]):
        self.names = {s.name for s in specs_for(node_name)}
        self.current = current
        self.apply = apply

    def check(self, updates: Mapping[str, Any]) -> tuple[dict, str | None]:
        """Return (checked updates, None) or ({}, reason)."""
        checked = {}
        for name, value in updates.items():
            if name not in self.names:
                continue  # use_sim_time and other rclpy-owned parameters: not ours
            try:
                checked[name] = P.check_value(name, value)
            except P.ParamError as exc:
                return {}, str(exc)
        merged = dict(self.current())
        merged.update(checked)
        try:
            P.check_cross(merged)
        except P.ParamError as exc:
            return {}, str(exc)
        return checked, None

    def on_set(self, parameters) -> Any:
        """rclpy on-set-parameters callback."""
        from rcl_interfaces.msg import SetParametersResult

        updates = {p.name: p.value for p in parameters}
        checked, reason = self.check(updates)
        if reason is None and checked:
            try:
                self.apply(checked)
            except (P.ParamError, ValueError) as exc:
                reason = str(exc)
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def pre_set(self, parameters) -> list:
        """rclpy pre-set callback: coerce lossless number types before rclpy's type check."""
        from rclpy.parameter import Parameter

        out = []
        for p in parameters:
            spec = P.SPECS.get(p.name)
            if spec is not None and p.name in self.names:
                v = coerce_for_ros(spec, p.value)
                if v is not p.value and type(v) is not type(p.value):
                    p = Parameter(p.name, value=v)
            out.append(p)
        return out


def declare_from_table(node, node_name: str) -> dict[str, Any]:
    """Declare the rows of ``node_name`` on the rclpy ``node``; return the values in effect.

    Overrides (``-p``, ``--params-file``) of the wrong number type are coerced first when that is
    lossless. A value out of range or of the wrong type raises ``ParamError`` naming the parameter;
    the caller reports it and exits.
    """
    from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
    from rclpy.parameter import Parameter

    specs = specs_for(node_name)
    overrides = getattr(node, "_parameter_overrides", None)  # rclpy keeps -p/--params-file here
    values = {}
    for spec in specs:
        if isinstance(overrides, dict) and spec.name in overrides:
            raw = overrides[spec.name].value
            fixed = coerce_for_ros(spec, raw)
            if type(fixed) is not type(raw):
                overrides[spec.name] = Parameter(spec.name, value=fixed)
            P.check_value(spec.name, fixed)  # ParamError with the table's reason
        try:
            param = node.declare_parameter(spec.name, spec.default, descriptor_for(spec))
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            raise P.ParamError(spec.name, str(exc)) from None
        values[spec.name] = P.check_value(spec.name, param.value)
    P.check_cross(values)
    return values


# --- the parameter file ------------------------------------------------------------------------

def _yaml_scalar(spec: P.ParamSpec, value: Any) -> str:
    if spec.type is str:
        return "'" + str(value).replace("'", "''") + "'"
    if spec.type is bool:
        return "true" if value else "false"
    if spec.type is float:
        text = repr(float(value))
        return text if ("." in text or "e" in text or "inf" in text or "nan" in text) else text + ".0"
    return str(int(value))


def _short_applies(spec: P.ParamSpec) -> str:
    if spec.name == "level":
        return "set: reloads the level"
    if spec.name.startswith("record."):
        return "at start"
    return {"live": "live", "next_rope": "next rope", "reset": "on reset"}.get(spec.applies, spec.applies)


def _nest(specs: Iterable[P.ParamSpec]) -> dict:
    tree: dict = {}
    for spec in specs:
        node = tree
        parts = spec.name.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = spec
    return tree


def _emit(tree: dict, indent: int, lines: list[str]) -> None:
    pad = " " * indent
    for key, item in tree.items():
        if isinstance(item, dict):
            lines.append(f"{pad}{key}:")
            _emit(item, indent + 2, lines)
        else:
            spec = item
            note = spec.unit + ", " if spec.unit not in ("", "1") else ""
            note += spec.range_text().replace(" \\| ", " | ")
            lines.append(f"{pad}{key}: {_yaml_scalar(spec, spec.default)}  # {note}; {_short_applies(spec)}")


def yaml_text() -> str:
    """The default parameter file for ``--ros-args --params-file``, generated from the table."""
    lines = [
        "# rope_sim parameters, the defaults of every row of rope_sim/core/params.py.",
        "# Generated: python -m rope_sim.adapters.ros.params_bridge --write config/rope_sim.yaml",
        "# (a test checks this file against the table). Use with:",
        "#   sim --ros-args --params-file config/rope_sim.yaml",
        "# Each value is commented with its unit, its range and when a change applies.",
    ]
    for node_name in NODE_NAMES:
        lines.append(f"{node_name}:")
        lines.append("  ros__parameters:")
        _emit(_nest(specs_for(node_name)), 4, lines)
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Print or write the rope_sim ROS parameter file.")
    ap.add_argument("--write", metavar="PATH", help="write the file here instead of printing it")
    args = ap.parse_args(argv)
    text = yaml_text()
    if args.write:
        with open(args.write, "w", encoding="utf-8") as fh:
            fh.write(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
