"""The parameter table: the single source of truth for every tunable.

Each row names a parameter exactly as users see it: as a ROS parameter (on the
node in ``node``), as a scenario ``params`` key, and as a row of the table in
docs/parameters.md. The ROS adapters declare their parameters from this table,
the scenario loader validates against it, and ``python -m rope_sim.tools.build_docs``
renders docs/parameters.md from it (a test fails when the page is stale).

``applies`` says when a change takes effect:
  - ``live``: on the next step, including on the rope that exists now;
  - ``next_rope``: on the next rope fired (structural rope settings);
  - ``reset``: on the next world reset (respawn);
  - ``start``: when the sim node starts (recording sinks).
``scope`` is ``core`` for parameters of the simulation itself (valid in
scenarios) and ``ros`` for settings of the ROS nodes only.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

__all__ = [
    "ParamSpec",
    "ParamError",
    "PARAMS",
    "SPECS",
    "defaults",
    "core_defaults",
    "check_value",
    "check_cross",
    "validate_updates",
    "markdown_table",
]


class ParamError(ValueError):
    """A parameter value was rejected; ``name`` says which and ``reason`` why."""

    def __init__(self, name: str, reason: str):
        super().__init__(f"parameter '{name}': {reason}")
        self.name = name
        self.reason = reason


@dataclass(frozen=True)
class ParamSpec:
    name: str
    type: type  # float, int, str or bool
    default: Any
    unit: str
    description: str
    applies: str = "live"  # live | next_rope | reset | start
    node: str = "world"  # world | rope | teleop_keyboard: the ROS node that owns it
    scope: str = "core"  # core | ros
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] | None = None

    def range_text(self) -> str:
        if self.type is bool:
            return "true \\| false"
        if self.choices:
            return " \\| ".join(self.choices)
        if self.min is not None and self.max is not None:
            return f"{_fmt(self.min)} … {_fmt(self.max)}"
        return "any"


def _fmt(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if v != 0 and (abs(v) >= 1e5 or abs(v) < 1e-3):
            return f"{v:.0e}"
        return f"{v:g}"
    return str(v)


_F, _I, _S = float, int, str

PARAMS: tuple[ParamSpec, ...] = (
    # --- world ---------------------------------------------------------------
    ParamSpec("gravity", _F, 9.81, "m/s²", "Downward gravitational acceleration (acts along −y).",
              min=0.0, max=100.0),
    ParamSpec("avatar.mass", _F, 5.0, "kg", "Mass of the avatar box: how hard the rope pulls it and it pulls the rope.",
              min=0.01, max=1000.0),
    ParamSpec("avatar.move_speed", _F, 5.0, "m/s", "Walking speed on the ground and top steering speed in the air.",
              min=0.0, max=50.0),
    ParamSpec("avatar.jump_speed", _F, 7.0, "m/s",
              "Upward take-off speed of a jump (a velocity, so jump height does not depend on the mass).",
              min=0.0, max=50.0),
    ParamSpec("avatar.air_accel", _F, 12.0, "m/s²",
              "Horizontal acceleration from the arrows while airborne or swinging on a rope.",
              min=0.0, max=200.0),
    ParamSpec("avatar.size", _F, 0.6, "m", "Side of the square avatar box.", applies="reset",
              min=0.1, max=4.0),
    ParamSpec("physics.rate", _I, 60, "Hz", "Frames per simulated second; each frame is one fixed step of 1/rate s.",
              min=10, max=1000),
    ParamSpec("physics.substeps", _I, 2, "1",
              "Substeps per frame (at least): gravity, contacts and the rope's constraint projection run this "
              "often. A chain whose points would move more than one spacing in a substep takes more.",
              min=1, max=64),
    ParamSpec("physics.iterations", _I, 30, "1",
              "Most Newton passes of the rope's length projection per substep (stops early once converged).",
              min=1, max=100),
    # --- rope ----------------------------------------------------------------
    ParamSpec("rope.type", _S, "spring", "", "Rope model of the next rope fired.", applies="next_rope", node="rope",
              choices=("spring", "rigid", "straight")),
    ParamSpec("rope.spring_method", _S, "xpbd", "",
              "Spring rope solver: 'xpbd' (compliant length projection, stable at any stiffness) or "
              "'explicit' (the prototype's force law, a reference that can blow up).",
              applies="next_rope", node="rope", choices=("xpbd", "explicit")),
    ParamSpec("rope.segment_length", _F, 0.25, "m",
              "Spacing of rope points (spring, rigid): the prototype's 'density'.", applies="next_rope",
              node="rope", min=0.05, max=2.0),
    ParamSpec("rope.min_length", _F, 1.0, "m", "Shortest rope: firing nearer is rejected; reeling stops here.",
              node="rope", min=0.1, max=100.0),
    ParamSpec("rope.max_length", _F, 12.0, "m", "Longest rope: firing farther is rejected; reeling stops here.",
              node="rope", min=0.1, max=100.0),
    ParamSpec("rope.mass", _F, 0.05, "kg", "Mass of the whole rope, spread over its points.", applies="next_rope",
              node="rope", min=0.001, max=100.0),
    ParamSpec("rope.stiffness", _F, 20000.0, "N",
              "Axial stiffness EA: a rope of rest length L under tension T stretches by T·L/EA.",
              node="rope", min=100.0, max=1.0e8),
    ParamSpec("rope.damping", _F, 200.0, "N·s",
              "Axial damping: a force of damping × strain rate (a segment of rest length l: b = damping/l, N·s/m).",
              node="rope", min=0.0, max=1.0e6),
    ParamSpec("rope.reel_speed", _F, 2.0, "m/s", "Rate at which up/down change the rope's rest length.",
              node="rope", min=0.0, max=20.0),
    ParamSpec("rope.break_tension", _F, 0.0, "N",
              "Tension above which the rope snaps (0 = unbreakable).", node="rope", min=0.0, max=1.0e7),
    # --- ROS node settings (not simulation physics) ---------------------------
    ParamSpec("level", _S, "default.tmx", "",
              "Tiled map to load: a path, or a file name in the package's levels/ folder.",
              applies="reset", scope="ros"),
    ParamSpec("sim.real_time_factor", _F, 1.0, "1",
              "Simulated seconds per wall second the sim node aims for (ignored while sim.unpaced).",
              scope="ros", min=0.01, max=100.0),
    ParamSpec("sim.unpaced", bool, False, "",
              "Step as fast as the machine allows, on sim time (every step published with /clock), "
              "instead of pacing against the wall clock.", scope="ros"),
    ParamSpec("input.timeout", _F, 0.5, "s",
              "Input watchdog: held inputs from /cmd_vel or /joy are zeroed after this long without a message.",
              scope="ros", min=0.01, max=10.0),
    ParamSpec("joy.axis_x", _I, 0, "index", "Joy axis for horizontal movement (scaled by joy.scale_x).",
              scope="ros", min=0, max=31),
    ParamSpec("joy.axis_y", _I, 1, "index", "Joy axis for vertical aim and reel (scaled by joy.scale_y).",
              scope="ros", min=0, max=31),
    ParamSpec("joy.scale_x", _F, -1.0, "1",
              "Horizontal input per unit of joy.axis_x; -1 because the ROS joy driver reports left as +1.",
              scope="ros", min=-10.0, max=10.0),
    ParamSpec("joy.scale_y", _F, 1.0, "1",
              "Vertical input (+ = aim up, pay out) per unit of joy.axis_y; the joy driver reports up as +1.",
              scope="ros", min=-10.0, max=10.0),
    ParamSpec("joy.button_jump", _I, 0, "index", "Joy button that jumps.", scope="ros", min=0, max=31),
    ParamSpec("joy.button_fire", _I, 1, "index", "Joy button that fires the rope.", scope="ros", min=0, max=31),
    ParamSpec("joy.button_release", _I, 2, "index", "Joy button that releases the rope.", scope="ros",
              min=0, max=31),
    ParamSpec("record.path", _S, "", "",
              "Record the session to this .rrd file ('' = no recording).", applies="start", scope="ros"),
    ParamSpec("record.live", _S, "", "",
              "Stream to a Rerun viewer: '' (off), 'serve' (gRPC server on 127.0.0.1), or rerun+http://127.0.0.1:PORT/proxy.",
              applies="start", scope="ros"),
    # --- the keyboard teleop node (rope_sim.teleop_keyboard) ------------------
    ParamSpec("rate", _F, 20.0, "Hz", "Publish rate of /cmd_vel while a key is held.",
              node="teleop_keyboard", scope="ros", min=1.0, max=100.0),
    ParamSpec("key_timeout", _F, 0.6, "s",
              "A key counts as released when no auto-repeat of it arrived for this long; keep it above "
              "the terminal's initial auto-repeat delay (about 0.5 s).",
              node="teleop_keyboard", scope="ros", min=0.05, max=5.0),
)

SPECS: dict[str, ParamSpec] = {p.name: p for p in PARAMS}


def defaults(scope: str | None = None) -> dict[str, Any]:
    """Default values of every parameter (or of one scope)."""
    return {p.name: p.default for p in PARAMS if scope is None or p.scope == scope}


def core_defaults() -> dict[str, Any]:
    return defaults("core")


def check_value(name: str, value: Any) -> Any:
    """Return ``value`` coerced to the parameter's type, or raise ParamError."""
    spec = SPECS.get(name)
    if spec is None:
        raise ParamError(name, "unknown parameter")
    if spec.type is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParamError(name, f"expected a number, got {type(value).__name__} {value!r}")
        try:
            value = float(value)
        except OverflowError:  # an integer beyond the float range
            raise ParamError(name, "must be finite, got an integer beyond the float range") from None
        if not math.isfinite(value):
            raise ParamError(name, f"must be finite, got {value}")
    elif spec.type is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise ParamError(name, f"expected an integer, got {type(value).__name__} {value!r}")
    elif spec.type is str:
        if not isinstance(value, str):
            raise ParamError(name, f"expected a string, got {type(value).__name__} {value!r}")
    elif spec.type is bool:
        if not isinstance(value, bool):
            raise ParamError(name, f"expected true or false, got {value!r}")
    if spec.choices is not None and value not in spec.choices:
        raise ParamError(name, f"must be one of {', '.join(spec.choices)}; got {value!r}")
    if spec.min is not None and value < spec.min:
        raise ParamError(name, f"{value} is below the minimum {_fmt(spec.min)} {spec.unit}".rstrip())
    if spec.max is not None and value > spec.max:
        raise ParamError(name, f"{value} is above the maximum {_fmt(spec.max)} {spec.unit}".rstrip())
    return value


def check_cross(values: Mapping[str, Any]) -> None:
    """Rules between parameters; raise ParamError naming the parameter at fault."""
    lo, hi = values.get("rope.min_length"), values.get("rope.max_length")
    if lo is not None and hi is not None and lo > hi:
        raise ParamError("rope.min_length",
                         f"rope.min_length ({lo} m) must not exceed rope.max_length ({hi} m)")


def validate_updates(current: Mapping[str, Any], updates: Mapping[str, Any]) -> dict[str, Any]:
    """Validate ``updates`` against ``current``; return the merged dict.

    All or nothing: on any error ParamError is raised and nothing is merged.
    """
    checked = {name: check_value(name, value) for name, value in updates.items()}
    merged = dict(current)
    merged.update(checked)
    check_cross(merged)
    return merged


def markdown_table(scope: str | None = None) -> str:
    """The Markdown table of parameters (docs/parameters.md, by tools/build_docs.py)."""
    rows = ["| name | node | type | unit | default | range | applies | description |",
            "|---|---|---|---|---|---|---|---|"]
    for p in PARAMS:
        if scope is not None and p.scope != scope:
            continue
        default = f"'{p.default}'" if p.type is str else _fmt(p.default)
        rows.append(f"| `{p.name}` | /{p.node} | {p.type.__name__} | {p.unit or '—'} | {default} | "
                    f"{p.range_text()} | {p.applies.replace('_', ' ')} | {p.description} |")
    return "\n".join(rows)
