"""Fuzzing with hypothesis (issue 7): parameters, level files, scenario files, input messages.

Each property runs a bounded number of examples (``max_examples`` below) so the suite stays fast;
conftest disables hypothesis' deadline. What must hold:

(a) core parameters: moved to core/test_param_validation.py (the same values, from param_values.py).
(b) the same through the ROS parameter services of ONE running sim (module fixture), with raw
    rcl_interfaces messages of every ParameterType: rejected with a reason and get_parameters
    shows the old value, or accepted and /avatar/odom stays finite.
(c) level files (truncated, byte flips, UTF-16 / Latin-1, missing layers, zero and huge sizes):
    ``load_level`` raises LevelError naming the file, or loads; never another exception.
(d) scenario files (mutated keys, types, values): ScenarioError naming the file, or it loads and
    runs 1 s with finite samples; the CLI returns 2 with a message and no traceback.
(e) input through ``World.set_input`` and /cmd_vel, /joy of the running sim: garbage is ignored,
    the sim keeps stepping, odom stays finite, the warning is throttled.

Findings that were bugs elsewhere are kept as plain regression tests (huge integers, malformed parameter types).
"""
from __future__ import annotations

import copy
import dataclasses
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from param_values import in_range, world_is_finite

from rope_sim.core import params as P
from rope_sim.core.level import LevelError, load_level
from rope_sim.core.scenario import ScenarioError, load_scenario, run
from rope_sim.core.world import World
from rope_sim.paths import find_level
from ros_probe import REPO, RunningSim, clock_advances, sim_env  # tests/ is on pythonpath (pytest.ini)

DEFAULT_TMX = Path(find_level("default"))
LEVEL = load_level(str(DEFAULT_TMX))
CORE_SPECS = [s for s in P.PARAMS if s.scope == "core"]
FAST = settings(max_examples=60, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


# =================================================================================================
# (c) level files
# =================================================================================================

TMX = DEFAULT_TMX.read_bytes()
TMX_TEXT = TMX.decode("utf-8")


def _check_level(tmp_path: Path, data: bytes, name: str = "fuzz.tmx"):
    path = tmp_path / name
    path.write_bytes(data)
    try:
        level = load_level(str(path))
    except LevelError as e:
        assert str(path) in str(e), str(e)
        assert e.problem
        return e
    # it loaded: it must be a usable level
    assert level.width > 0 and level.height > 0 and len(level.blocks) > 0
    return level


@settings(max_examples=150, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.integers(0, len(TMX.rstrip()) - 1))
def test_truncated_level_is_a_level_error(tmp_path, cut):
    res = _check_level(tmp_path, TMX[:cut])
    assert isinstance(res, LevelError)  # a prefix never has the closing </map>


@settings(max_examples=150, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(flips=st.lists(st.tuples(st.integers(0, len(TMX) - 1), st.integers(1, 255)), min_size=1, max_size=8))
def test_byte_flips_give_a_level_error_or_a_level(tmp_path, flips):
    data = bytearray(TMX)
    for pos, mask in flips:
        data[pos] ^= mask
    res = _check_level(tmp_path, bytes(data))
    if isinstance(res, LevelError):
        assert not res.problem.startswith("unexpected"), res.problem  # not only the safety net


def _billion_laughs(t: str) -> bytes:
    """An entity expanding to 10**9 'lol's in the layer name (expat >= 2.4 refuses to expand it)."""
    ents = ['<!ENTITY lol0 "lol">'] + [f'<!ENTITY lol{i} "{("&lol%d;" % (i - 1)) * 10}">' for i in range(1, 10)]
    body = t.split("?>", 1)[1].replace('name="terrain"', 'name="&lol9;"')
    return ('<?xml version="1.0"?><!DOCTYPE map [' + "".join(ents) + "]>" + body).encode()


@pytest.mark.parametrize("variant", ["utf-16", "utf-16-le", "utf-32", "latin1-garbage", "bom-utf8",
                                     "nul-bytes", "empty", "no-layer", "no-objectgroup", "no-spawn",
                                     "no-ppm", "zero-width", "zero-height", "huge-width", "huge-both",
                                     "negative-width", "layer-size-mismatch", "tile-size-zero",
                                     "non-square", "csv-garbage", "base64-garbage", "zlib-garbage",
                                     "gid-overflow", "nan-ppm", "deep-groups", "billion-laughs"])
def test_level_variants_are_level_errors_naming_the_file(tmp_path, variant):
    t = TMX_TEXT
    data = {
        "utf-16": lambda: t.encode("utf-16"),
        "utf-16-le": lambda: t.encode("utf-16-le"),
        "utf-32": lambda: t.encode("utf-32"),
        "latin1-garbage": lambda: t.replace("terrain", "terr\u00e4in\u00ff").encode("latin-1"),
        "bom-utf8": lambda: b"\xef\xbb\xbf" + TMX,
        "nul-bytes": lambda: TMX[:500] + b"\x00" * 64 + TMX[500:],
        "empty": lambda: b"",
        "no-layer": lambda: re.sub(r"<layer.*?</layer>", "", t, flags=re.S).encode(),
        "no-objectgroup": lambda: re.sub(r"<objectgroup.*?</objectgroup>", "", t, flags=re.S).encode(),
        "no-spawn": lambda: t.replace('name="spawn"', 'name="start"').encode(),
        "no-ppm": lambda: re.sub(r"<properties>.*?</properties>", "", t, count=1, flags=re.S).encode(),
        "zero-width": lambda: t.replace('width="100"', 'width="0"').encode(),
        "zero-height": lambda: t.replace('height="56"', 'height="0"').encode(),
        "huge-width": lambda: t.replace('width="100"', 'width="100000"').encode(),
        "huge-both": lambda: (t.replace('width="100"', 'width="100000"')
                              .replace('height="56"', 'height="100000"').encode()),
        "negative-width": lambda: t.replace('width="100"', 'width="-100"').encode(),
        "layer-size-mismatch": lambda: t.replace('name="terrain" width="100"', 'name="terrain" width="99"').encode(),
        "tile-size-zero": lambda: t.replace('tilewidth="16" tileheight="16" infinite',
                                            'tilewidth="0" tileheight="0" infinite').encode(),
        "non-square": lambda: t.replace('tileheight="16" infinite', 'tileheight="8" infinite').encode(),
        "csv-garbage": lambda: t.replace("1,0,0,0,0", "1,x,0,\u00e9,0", 1).encode(),
        "base64-garbage": lambda: re.sub(r'<data encoding="csv">.*?</data>',
                                         '<data encoding="base64">!!!notbase64</data>', t, flags=re.S).encode(),
        "zlib-garbage": lambda: re.sub(r'<data encoding="csv">.*?</data>',
                                       '<data encoding="base64" compression="zlib">eJzLSM3JyQcABiwCFQ==</data>',
                                       t, flags=re.S).encode(),
        "gid-overflow": lambda: t.replace("1,0,0,0,0", "99999999999,0,0,0,0", 1).encode(),
        "nan-ppm": lambda: t.replace('type="float" value="50"', 'type="float" value="nan"').encode(),
        "deep-groups": lambda: (t.replace("<layer ", "<group>" * 200 + "<layer ")
                                .replace("</layer>", "</layer>" + "</group>" * 200).encode()),
        "billion-laughs": lambda: _billion_laughs(t),
    }[variant]()
    res = _check_level(tmp_path, data)
    if variant in ("bom-utf8", "utf-16-le"):
        # harmless either way: a UTF-8 byte-order mark is skipped, and expat recognises BOM-less
        # UTF-16 by its "<\0?\0" pattern, so that file loads as the same level
        assert isinstance(res, LevelError) or res.blocks == LEVEL.blocks
        return
    assert isinstance(res, LevelError), f"{variant} loaded"
    assert not res.problem.startswith("unexpected"), res.problem


# =================================================================================================
# (d) scenario files
# =================================================================================================

BASE_SCENARIO = {
    "description": "fuzz base",
    "level": str(DEFAULT_TMX),
    "duration": 1.0,
    "sample_rate": 20,
    "params": {"rope.type": "spring", "gravity": 9.81},
    "inputs": [
        {"t": 0.0, "move": [0, 1]},
        {"t": 0.1, "move": [0, 1], "fire": True},
        {"t": 0.3, "move": [0, -1], "set": {"rope.reel_speed": 3.0}},
        {"t": 0.6, "move": [1, 0], "jump": True},
        {"t": 0.8, "release": True},
    ],
}

ANY_VALUE = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-(2 ** 63), 2 ** 63), st.floats(), st.text(max_size=8),
              st.sampled_from(["default.tmx", "spring", "rigid", "straight", "xpbd", "explicit",
                               "/nonexistent/x.tmx"])),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=6,
)
KEYS = st.sampled_from(sorted(set(BASE_SCENARIO) | {"avatar_start", "rope_at_start", "bogus"}))
PARAM_KEYS = st.sampled_from([s.name for s in P.PARAMS] + ["rope.bogus", ""])
INPUT_KEYS = st.sampled_from(["t", "move", "jump", "fire", "release", "set", "bogus"])


@st.composite
def mutated_scenario(draw):
    doc = copy.deepcopy(BASE_SCENARIO)
    for _ in range(draw(st.integers(1, 3))):
        if not isinstance(doc, dict):
            break  # replaced as a whole by a non-mapping
        op = draw(st.sampled_from(["top_value", "top_delete", "param_value", "param_key", "input_value",
                                   "input_delete_key", "input_swap", "rope_at_start", "avatar_start",
                                   "whole"]))
        if op == "top_value":
            doc[draw(KEYS)] = draw(ANY_VALUE)
        elif op == "top_delete" and doc:
            doc.pop(draw(st.sampled_from(sorted(doc))), None)
        elif op == "param_value" and isinstance(doc.get("params"), dict):
            spec = draw(st.sampled_from(CORE_SPECS))
            doc["params"][spec.name] = draw(st.one_of(in_range(spec), ANY_VALUE))
        elif op == "param_key" and isinstance(doc.get("params"), dict):
            doc["params"][draw(PARAM_KEYS)] = draw(ANY_VALUE)
        elif op == "input_value" and isinstance(doc.get("inputs"), list) and doc["inputs"]:
            entry = doc["inputs"][draw(st.integers(0, len(doc["inputs"]) - 1))]
            if isinstance(entry, dict):
                entry[draw(INPUT_KEYS)] = draw(ANY_VALUE)
        elif op == "input_delete_key" and isinstance(doc.get("inputs"), list) and doc["inputs"]:
            entry = doc["inputs"][draw(st.integers(0, len(doc["inputs"]) - 1))]
            if isinstance(entry, dict) and entry:
                entry.pop(draw(st.sampled_from(sorted(entry))), None)
        elif op == "input_swap" and isinstance(doc.get("inputs"), list) and len(doc["inputs"]) > 1:
            doc["inputs"].reverse()
        elif op == "rope_at_start":
            doc["rope_at_start"] = {"anchor": [draw(st.floats(-5, 40)), draw(st.floats(-5, 20))]} if draw(
                st.booleans()) else draw(ANY_VALUE)
        elif op == "avatar_start":
            doc["avatar_start"] = [draw(st.floats(-2, 34)), draw(st.floats(-2, 20))]
        elif op == "whole":
            doc = draw(ANY_VALUE)
    return doc


def _write_yaml(path: Path, doc) -> None:
    path.write_text(yaml.safe_dump(doc, allow_unicode=True), encoding="utf-8")


def _check_scenario(path: Path) -> str:
    try:
        scn = load_scenario(str(path))
    except ScenarioError as e:
        assert str(path) in str(e), str(e)
        return "rejected"
    scn = dataclasses.replace(scn, duration=min(scn.duration, 1.0))
    try:
        with np.errstate(all="ignore"):
            result = run(scn)
    except ScenarioError as e:  # found only when building the world (level, rope_at_start)
        assert str(path) in str(e), str(e)
        return "rejected at build"
    for s in result["samples"]:
        a = s["avatar"]
        assert all(math.isfinite(a[k]) for k in ("x", "y", "vx", "vy"))
    assert result["summary"]["sim_seconds"] == pytest.approx(scn.duration, abs=0.02)
    return "ran"


@settings(max_examples=60, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(doc=mutated_scenario())
def test_mutated_scenarios_are_rejected_naming_the_file_or_run(tmp_path, doc, capsys):
    from rope_sim import scenario as cli

    path = tmp_path / "fuzz.yaml"
    _write_yaml(path, doc)
    outcome = _check_scenario(path)
    if outcome != "ran":  # the CLI: status 2 and one message naming the file (an exception = traceback)
        capsys.readouterr()
        assert cli.main([str(path), "--out", str(tmp_path / "out.json")]) == 2
        err = capsys.readouterr().err
        assert err.startswith("scenario: error: ") and str(path) in err
        assert not (tmp_path / "out.json").exists()


@settings(max_examples=60, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.integers(0, 400), flip=st.tuples(st.integers(0, 399), st.integers(1, 255)))
def test_truncated_or_flipped_scenario_bytes(tmp_path, cut, flip):
    raw = bytearray(yaml.safe_dump(BASE_SCENARIO).encode())
    assume(flip[0] < len(raw))
    raw[flip[0]] ^= flip[1]
    path = tmp_path / "bytes.yaml"
    path.write_bytes(bytes(raw[:cut]) if cut < len(raw) else bytes(raw))
    _check_scenario(path)


def _cli(path: Path, tmp_path: Path):
    return subprocess.run([sys.executable, "-m", "rope_sim.scenario", str(path), "--out", str(tmp_path / "o.json")],
                          capture_output=True, text=True, env=sim_env(0), cwd=str(REPO), timeout=120)


def test_cli_exits_2_without_traceback_on_broken_scenarios(tmp_path):
    """The real process (the property above calls main() in-process for every rejected example)."""
    cases = {
        "not_yaml.yaml": "level: [unclosed\n",
        "utf16.yaml": None,
        "missing_level.yaml": yaml.safe_dump({**BASE_SCENARIO, "level": "/nonexistent/x.tmx"}),
    }
    for name, text in cases.items():
        path = tmp_path / name
        if text is None:
            path.write_bytes(yaml.safe_dump(BASE_SCENARIO).encode("utf-16"))
        else:
            path.write_text(text)
        res = _cli(path, tmp_path)
        assert res.returncode == 2, (name, res.stderr)
        assert "Traceback" not in res.stderr and str(path) in res.stderr, (name, res.stderr)


def test_cli_huge_integer_in_scenario_exits_2(tmp_path):
    path = tmp_path / "huge.yaml"
    path.write_text(yaml.safe_dump({**BASE_SCENARIO, "duration": 1}).replace("duration: 1", "duration: 1" + "0" * 400))
    res = _cli(path, tmp_path)
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr


# =================================================================================================
# (e) input in the core
# =================================================================================================

JUNK_NUMBER = st.one_of(st.floats(), st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 1e3, 1000.5]),
                        st.integers(-(2 ** 70), 2 ** 70), st.text(max_size=4), st.none(), st.booleans(),
                        st.lists(st.floats(), max_size=2), st.complex_numbers(max_magnitude=10))


@FAST
@given(mx=JUNK_NUMBER, my=JUNK_NUMBER, jump=st.one_of(st.booleans(), st.none(), st.floats(), st.text(max_size=3)))
def test_world_set_input_ignores_garbage_or_clamps(mx, my, jump):
    world = World(LEVEL)
    world.set_input(0.5, 0.0)
    world.step(2)
    before = world.move
    reason = world.set_input(mx, my, jump)
    if reason is not None:
        assert isinstance(reason, str) and reason
        assert world.move == before  # ignored: the last good input is kept
    else:
        assert all(-1.0 <= m <= 1.0 for m in world.move)
    world.set_input(*world.move)
    world.fire()
    for _ in range(30):
        world.step()
        assert world_is_finite(world)


# =================================================================================================
# (b), (e) through the running sim: ONE process for the module
# =================================================================================================

@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    s = RunningSim(tmp_path_factory.mktemp("fuzz_sim"), "-p", "input.timeout:=0.5", name="fuzz_sim")
    try:
        yield s
    finally:
        code = s.close()
        log = s.log()
        assert "Traceback" not in log, log
        assert code == 0, log


def _ros_param_msg(name: str, kind: int, value):
    from rcl_interfaces.msg import Parameter as ParamMsg
    from rcl_interfaces.msg import ParameterType as T
    from rcl_interfaces.msg import ParameterValue

    v = ParameterValue(type=kind)
    field = {T.PARAMETER_BOOL: "bool_value", T.PARAMETER_INTEGER: "integer_value", T.PARAMETER_DOUBLE: "double_value",
             T.PARAMETER_STRING: "string_value", T.PARAMETER_BYTE_ARRAY: "byte_array_value",
             T.PARAMETER_BOOL_ARRAY: "bool_array_value", T.PARAMETER_INTEGER_ARRAY: "integer_array_value",
             T.PARAMETER_DOUBLE_ARRAY: "double_array_value", T.PARAMETER_STRING_ARRAY: "string_array_value"}.get(kind)
    if field is not None:
        setattr(v, field, value)
    return ParamMsg(name=name, value=v)


def _ros_value(kind: int):
    """A value that fits the message field of ParameterType ``kind`` (hypothesis strategy)."""
    from rcl_interfaces.msg import ParameterType as T

    return {
        T.PARAMETER_NOT_SET: st.none(),
        T.PARAMETER_BOOL: st.booleans(),
        T.PARAMETER_INTEGER: st.one_of(st.integers(-(2 ** 63), 2 ** 63 - 1), st.integers(-5, 2000)),
        T.PARAMETER_DOUBLE: st.one_of(st.floats(), st.sampled_from([math.nan, math.inf, -math.inf, 0.0, -1.0, 1e308])),
        T.PARAMETER_STRING: st.one_of(st.text(max_size=12), st.sampled_from(
            ["spring", "rigid", "straight", "explicit", "xpbd", "default.tmx", "", "/etc/passwd", "../x.tmx"])),
        T.PARAMETER_BYTE_ARRAY: st.lists(st.binary(min_size=1, max_size=1), max_size=3),
        T.PARAMETER_BOOL_ARRAY: st.lists(st.booleans(), max_size=3),
        T.PARAMETER_INTEGER_ARRAY: st.lists(st.integers(-100, 100), max_size=3),
        T.PARAMETER_DOUBLE_ARRAY: st.lists(st.floats(allow_nan=False, allow_infinity=False), max_size=3),
        T.PARAMETER_STRING_ARRAY: st.lists(st.text(max_size=4), max_size=3),
    }[kind]


@st.composite
def ros_param(draw):
    spec = draw(st.sampled_from([s for s in P.PARAMS if s.node in ("world", "rope")]))  # the sim's
    kind = draw(st.integers(0, 9))  # every valid ParameterType (99 etc.: see test_load_faults)
    ros_type = {float: 3, int: 2, str: 4, bool: 1}[spec.type]
    if draw(st.booleans()):
        kind = ros_type  # the right type half of the time, with any value (in range or not)
        value = draw(st.one_of(_ros_value(kind), in_range(spec).map(
            lambda v: float(v) if spec.type is float else v)))
    else:
        value = draw(_ros_value(kind))
    if spec.name.startswith("record.") and kind == 4:
        value = draw(st.sampled_from(["", "/proc/nope.rrd"]))  # never start a real recording here
    if spec.name == "level" and kind == 4 and value not in ("", "default.tmx"):
        value = draw(st.sampled_from(["nope.tmx", "/etc/passwd", str(DEFAULT_TMX), "", "levels"]))
    return spec, kind, value


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def _odom_finite(sim, n: int = 2) -> bool:
    from nav_msgs.msg import Odometry

    odom = sim.probe.listen("/avatar/odom", Odometry)
    assert sim.probe.wait_for(lambda: len(odom) >= n, 10.0), "no /avatar/odom"
    return all(math.isfinite(v) for m in odom for v in (
        m.pose.pose.position.x, m.pose.pose.position.y, m.twist.twist.linear.x, m.twist.twist.linear.y))


ROS_STATS = {"accepted": 0, "rejected": 0}


@pytest.mark.ros
@settings(max_examples=80, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(case=ros_param())
def test_ros_set_parameters_rejected_with_reason_or_accepted_and_finite(sim, case):
    spec, kind, value = case
    node = spec.node
    p = sim.probe
    (old,) = p.get(node, spec.name)
    (res,) = p.set_raw(node, [_ros_param_msg(spec.name, kind, value)])
    assert sim.proc.poll() is None, sim.log()
    (now,) = p.get(node, spec.name)
    if not res.successful:
        ROS_STATS["rejected"] += 1
        assert res.reason, (spec.name, kind, value)
        assert _same(now, old), (spec.name, value, old, now)
        return
    ROS_STATS["accepted"] += 1
    try:
        assert type(now) is spec.type
        assert P.check_value(spec.name, now) == now  # what was accepted is valid per the table
        if spec.name not in ("sim.real_time_factor", "physics.rate"):  # slow tick rates: checked below
            assert _odom_finite(sim)
    finally:
        (back,) = p.set_raw(node, [_ros_param_msg(spec.name, {float: 3, int: 2, str: 4, bool: 1}[spec.type], old)])
        assert back.successful, back.reason
    assert _odom_finite(sim)


@pytest.mark.ros
def test_ros_params_fuzz_summary_and_cross_rule(sim):
    p = sim.probe
    (res,) = p.set_raw("rope", [_ros_param_msg("rope.min_length", 3, 50.0)])
    assert not res.successful and "rope.max_length" in res.reason
    assert p.get("rope", "rope.min_length", "rope.max_length") == [1.0, 12.0]
    # both in one atomic request through set_parameters_atomically
    from rcl_interfaces.srv import SetParametersAtomically

    req = SetParametersAtomically.Request(parameters=[_ros_param_msg("rope.max_length", 3, 60.0),
                                                      _ros_param_msg("rope.stiffness", 3, math.nan)])
    r = p.call(SetParametersAtomically, "/rope/set_parameters_atomically", req).result
    assert not r.successful and r.reason
    assert p.get("rope", "rope.max_length", "rope.stiffness") == [12.0, 20000.0]
    print(f"\nROS parameter fuzz: {ROS_STATS}")


JUNK_FLOAT = st.one_of(st.floats(), st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 1e4, 1001.0]))


@pytest.mark.ros
@settings(max_examples=40, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(twist=st.tuples(JUNK_FLOAT, JUNK_FLOAT, JUNK_FLOAT, JUNK_FLOAT),
       axes=st.lists(JUNK_FLOAT, max_size=3), buttons=st.lists(st.integers(-2 ** 31, 2 ** 31 - 1), max_size=3))
def test_ros_garbage_input_keeps_the_sim_finite(sim, twist, axes, buttons):
    from geometry_msgs.msg import Twist
    from sensor_msgs.msg import Joy

    p = sim.probe
    t = Twist()
    t.linear.x, t.linear.y, t.linear.z, t.angular.z = twist
    for _ in range(3):
        p.publish("/cmd_vel", t)
        p.publish("/joy", Joy(axes=[float(a) for a in axes], buttons=buttons))
    p.spin_for(0.03)
    assert sim.proc.poll() is None, sim.log()
    assert _odom_finite(sim)


@pytest.mark.ros
def test_ros_garbage_burst_warns_throttled(sim):
    """2000 bad /cmd_vel and 2000 short /joy in about 2 s: ignored, and only a few warning lines."""
    from geometry_msgs.msg import Twist
    from sensor_msgs.msg import Joy
    from std_srvs.srv import Trigger

    p = sim.probe
    assert p.call(Trigger, "/world/reset").success
    p.spin_for(0.5)
    n_cmd0 = sim.log().count("ignored /cmd_vel")
    n_joy0 = sim.log().count("ignored /joy")
    x0 = None
    from nav_msgs.msg import Odometry

    odom = p.listen("/avatar/odom", Odometry)
    assert p.wait_for(lambda: len(odom) > 0)
    x0 = odom[-1].pose.pose.position.x
    bad = [Twist(), Twist(), Twist()]
    bad[0].linear.x = math.nan
    bad[1].linear.y = math.inf
    bad[2].linear.x = 1e9
    joys = [Joy(axes=[], buttons=[]), Joy(axes=[1.0], buttons=[1]), Joy(axes=[math.nan, 1.0], buttons=[0, 1, 0])]
    for i in range(2000):
        p.publish("/cmd_vel", bad[i % 3])
        p.publish("/joy", joys[i % 3])
        if i % 100 == 0:
            p.spin_for(0.1)
    p.spin_for(0.5)
    assert sim.proc.poll() is None
    log = sim.log()
    n_cmd, n_joy = log.count("ignored /cmd_vel") - n_cmd0, log.count("ignored /joy") - n_joy0
    print(f"\ngarbage burst: 2000 /cmd_vel + 2000 /joy -> {n_cmd} + {n_joy} warning lines")
    assert 1 <= n_cmd <= 5 and 1 <= n_joy <= 5, (n_cmd, n_joy)  # throttled to one per 2 s per kind
    assert _odom_finite(sim, 5)
    assert abs(odom[-1].pose.pose.position.x - x0) < 0.05  # nothing moved it
    sim_dt, wall = clock_advances(p, 0.5)
    assert sim_dt > 0
