"""Rerun logging, replay and what-if, and the demo (issue 5).

Every test writes into tmp_path; recordings are read back with rerun.chunk.RrdReader.
"""
from __future__ import annotations

import ipaddress

import json
import os
import shutil
import socket
import subprocess
import sys

from pathlib import Path

import numpy as np
import pytest

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

from rope_sim.adapters.rerun_log import (  # noqa: E402
    DRAW_ORDER, RecordingError, RerunObserver, parse_live_spec)
from rope_sim.core.scenario import load_scenario, parse_scenario, run  # noqa: E402
from rope_sim import replay as replay_mod  # noqa: E402


# --- helpers -------------------------------------------------------------------------------------
def _scenario(repo_root, **over):
    data = {
        "description": "test: hang from the ceiling, swing, fire again, release",
        "level": str(repo_root / "levels" / "default.tmx"),
        "duration": 2.5,
        "avatar_start": [14.0, 6.0],
        "rope_at_start": {"anchor": [16.0, 15.04]},
        "inputs": [
            {"t": 0.3, "move": [1, 0]},
            {"t": 0.8, "move": [0, 0], "set": {"rope.reel_speed": 3.0}},
            {"t": 1.0, "move": [0, -1]},
            {"t": 1.5, "move": [0, 1], "fire": True},
            {"t": 1.6, "move": [1, 1], "fire": True},
            {"t": 2.0, "release": True},
        ],
    }
    data.update(over)
    return parse_scenario(data, str(repo_root / "scenarios" / "test_inline.yaml"))


def _chunks(path):
    """entity path -> list of (is_static, record batch)."""
    out: dict[str, list] = {}
    for ch in RrdReader(str(path)).stream():
        out.setdefault(ch.entity_path, []).append((ch, ch.to_record_batch()))
    return out


def _column(batches, name):
    vals = []
    for _, b in batches:
        i = b.schema.get_field_index(name)
        if i >= 0:
            vals.extend(b.column(i).to_pylist())
    return vals


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, repo_root):
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    scn = _scenario(repo_root)
    result = run(scn, [RerunObserver.to_file(path)])
    return path, result, scn


# --- what the recording holds ----------------------------------------------------------------------
def test_entity_paths_and_timelines(recorded):
    path, result, _ = recorded
    chunks = _chunks(path)
    for ep in ("/meta", "/world", "/world/blocks", "/world/avatar/box", "/world/avatar/facing",
               "/world/rope/line", "/world/rope/points", "/world/aim", "/events", "/inputs",
               "/metrics/avatar/speed", "/metrics/rope/length", "/metrics/rope/rest_length",
               "/metrics/rope/stretch", "/metrics/rope/tension", "/metrics/energy",
               "/metrics/perf/step_time", "/metrics/perf/real_time_factor"):
        assert ep in chunks, f"{ep} missing; have {sorted(chunks)}"
    temporal = [ch for ch, _ in chunks["/world/avatar/box"] if not ch.is_static]
    assert temporal and all({"step", "sim_time"} <= set(ch.timeline_names) for ch in temporal)
    steps = sorted(_column(chunks["/world/avatar/box"], "step"))
    assert steps == list(range(result["summary"]["steps"] + 1))  # step 0 (start) .. last step
    # sim_time is a duration timeline in nanoseconds, step a sequence.
    for ch, b in chunks["/metrics/energy"]:
        if not ch.is_static:
            assert str(b.schema.field("sim_time").type).startswith("duration")
            assert str(b.schema.field("step").type) == "int64"


def test_blocks_are_static_and_match_the_level(recorded):
    path, _, scn = recorded
    from rope_sim.core.level import load_level

    level = load_level(scn.level_path)
    blocks = _chunks(path)["/world/blocks"]
    assert all(ch.is_static for ch, _ in blocks)
    half = [h for row in _column(blocks, "Boxes2D:half_sizes") for h in row]
    assert len(half) == len(level.blocks)


def test_y_is_flipped_so_the_world_is_upright(recorded):
    path, _, scn = recorded
    from rope_sim.core.level import load_level

    level = load_level(scn.level_path)
    world = _chunks(path)["/world"]
    assert all(ch.is_static for ch, _ in world)
    translation = np.array(_column(world, "Transform3D:translation")[-1]).ravel()
    scale = np.array(_column(world, "Transform3D:scale")[-1]).ravel()
    # displayed = scale * world + translation: a high point must get a smaller displayed y.
    display_y = lambda y: scale[1] * y + translation[1]  # noqa: E731
    assert display_y(level.height) == pytest.approx(0.0, abs=1e-5)
    assert display_y(0.0) == pytest.approx(level.height, abs=1e-5)
    assert display_y(15.04) < display_y(0.64)
    assert scale[0] == pytest.approx(1.0)


def test_rope_is_drawn_in_front_of_blocks_and_avatar(recorded):
    chunks = _chunks(recorded[0])
    rope = min(_column(chunks["/world/rope/line"], "LineStrips2D:draw_order"))
    rope_pts = min(v[0] for v in _column(chunks["/world/rope/points"], "Points2D:draw_order"))
    blocks = max(v[0] for v in _column(chunks["/world/blocks"], "Boxes2D:draw_order"))
    avatar = max(v[0] for v in _column(chunks["/world/avatar/box"], "Boxes2D:draw_order"))
    rope = rope[0] if isinstance(rope, list) else rope
    assert rope > blocks and rope > avatar and rope_pts > avatar
    assert rope == DRAW_ORDER["rope/line"]


def test_events_are_text_logs_with_levels(recorded):
    path, result, _ = recorded
    chunks = _chunks(path)
    texts = [t[0] if isinstance(t, list) else t for t in _column(chunks["/events"], "TextLog:text")]
    levels = [t[0] if isinstance(t, list) else t for t in _column(chunks["/events"], "TextLog:level")]
    assert len(texts) == len(result["events"])
    assert any(t.startswith("rope_attached") for t in texts)
    assert any(t.startswith("param_changed") and "rope.reel_speed" in t for t in texts)
    assert any(t.startswith("rope_released") for t in texts)
    assert "INFO" in levels


def test_aim_line_is_shown_briefly_after_a_fire(recorded):
    aim = _chunks(recorded[0])["/world/aim"]
    shown = sorted(s for ch, b in aim if "LineStrips2D:strips" in b.schema.names for s in _column([(ch, b)], "step"))
    cleared = sorted(s for ch, b in aim if "Clear:is_recursive" in b.schema.names for s in _column([(ch, b)], "step"))
    assert len(shown) == 2 and cleared  # the scenario fires twice, 0.1 s apart
    last = shown[-1]
    first_clear = min(c for c in cleared if c > last)
    assert 0.25 * 60 <= first_clear - last <= 0.35 * 60  # ~0.3 s at 60 Hz
    assert not [c for c in cleared if shown[0] < c < last]  # the second fire restarted the timer


def test_meta_holds_what_replay_needs(recorded):
    path, result, scn = recorded
    meta = json.loads(_column(_chunks(path)["/meta"], "TextDocument:text")[-1][0])
    assert meta["params"] == result["params"]
    assert meta["avatar_start"] == [14.0, 6.0]
    assert meta["rope_at_start"] == [16.0, 15.04]
    assert meta["physics_rate"] == 60
    assert meta["level"].endswith("default.tmx")
    inputs = _column(_chunks(path)["/inputs"], "TextDocument:text")
    assert len(inputs) == result["summary"]["steps"]
    first = json.loads(inputs[0][0])
    assert first["actions"][0][0] == "attach"  # rope_at_start is replayed as a command


def test_blueprint_is_in_the_file(recorded):
    assert RrdReader(str(recorded[0])).blueprints()


def test_unwritable_path_raises_oserror(tmp_path):
    with pytest.raises(OSError) as e:
        RerunObserver.to_file(tmp_path / "no" / "such" / "dir" / "x.rrd")
    assert isinstance(e.value, RecordingError) and "cannot record" in str(e.value)
    with pytest.raises(RecordingError):
        RerunObserver.to_file(tmp_path)  # a directory


def test_live_spec_only_loopback():
    for bad in (f"rerun+http://{ANY_ADDRESS}:9876/proxy", "rerun+http://10.1.2.3:9876/proxy",
                "rerun+http://127.0.0.1:9876/other", "tcp://127.0.0.1:1", "serve:notaport"):
        with pytest.raises(ValueError):
            parse_live_spec(bad)
    assert isinstance(parse_live_spec("rerun+http://127.0.0.1:9/proxy"), rr.GrpcSink)


ANY_ADDRESS = str(ipaddress.IPv4Address(0))  # the unspecified address: a live target must refuse it
LIVE_SPECS = ["serve", "serve:9877", " serve ", "serve:99999", "serve:0", "serve:", "serve:-1",
              "serve:notaport", "rerun+http://127.0.0.1:9876/proxy", "rerun+https://localhost:9/proxy",
              "rerun://127.0.0.1:9/proxy", "rerun+http://[::1]:9876/proxy",
              "rerun+http://127.0.0.1:99999/proxy", f"rerun+http://{ANY_ADDRESS}:9876/proxy",
              "rerun+http://127.0.0.1:9876/other", "rerun+http://127.0.0.1:9876", "tcp://127.0.0.1:1",
              "rerun+http://127.0.0.1.evil.example:9876/proxy", "", "yes"]


@pytest.mark.parametrize("spec", LIVE_SPECS)
def test_the_sim_check_and_the_sink_agree_on_record_live(spec):
    # Two validators used to disagree (serve:99999 passed the sim's check, then failed in Rerun).
    from rope_sim.adapters.ros.sim_core import check_live_spec

    problem = check_live_spec(spec)
    if problem is None:
        assert parse_live_spec(spec) is not None
    else:
        assert "record.live" in problem
        with pytest.raises(ValueError, match="record.live"):
            parse_live_spec(spec)
    assert (problem is None) == (spec.strip() in (
        "serve", "serve:9877", "rerun+http://127.0.0.1:9876/proxy", "rerun+https://localhost:9/proxy",
        "rerun://127.0.0.1:9/proxy", "rerun+http://[::1]:9876/proxy"))


@pytest.mark.ros
def test_sim_reports_a_bad_live_port_by_its_parameter(ros_domain_id, tmp_path):
    import time as _time

    import ros_probe

    log_path = tmp_path / "sim.log"
    proc = ros_probe.start_sim(ros_domain_id, log_path, "-p", "record.live:=serve:99999")
    try:
        deadline = _time.monotonic() + ros_probe.WAIT
        while "physics" not in log_path.read_text() and _time.monotonic() < deadline:
            assert proc.poll() is None, log_path.read_text()
            _time.sleep(0.1)
    finally:
        assert ros_probe.stop(proc) == 0, log_path.read_text()
    log = log_path.read_text()
    assert "not streaming to a viewer: record.live 'serve:99999'" in log and "65535" in log, log
    assert "Rerun recording disabled" not in log, log


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.skipif(shutil.which("ss") is None, reason="ss (iproute2) not installed")
def test_live_serve_binds_loopback_only(repo_root, tmp_path):
    port = _free_port()
    ob = RerunObserver.both(tmp_path / "both.rrd", f"serve:{port}")
    try:
        assert "127.0.0.1" in (ob.uri or "")
        out = subprocess.run(["ss", "-ltn"], capture_output=True, text=True).stdout
        local = [line.split()[3] for line in out.splitlines()[1:] if line.split()[3].endswith(f":{port}")]
        assert local and all(a.startswith("127.0.0.1:") for a in local), local
        run(_scenario(repo_root, duration=0.2), [ob])
    finally:
        ob.close()
    assert (tmp_path / "both.rrd").stat().st_size > 0


# --- replay and what-if ---------------------------------------------------------------------------
def test_replay_reproduces_the_trajectory_bit_for_bit(recorded, tmp_path):
    path, result, _ = recorded
    out = tmp_path / "replay.rrd"
    js = tmp_path / "replay.json"
    assert replay_mod.main([str(path), "--out", str(out), "--json", str(js)]) == 0
    a = replay_mod.read_recording(str(path)).positions
    b = replay_mod.read_recording(str(out)).positions
    assert len(a) == result["summary"]["steps"] + 1
    assert a.keys() == b.keys()
    assert all(a[s] == b[s] for s in a)  # exact float equality, every step
    data = json.loads(js.read_text())
    assert data["identical"] is True
    # the JSON samples equal the scenario runner's (sample_rate 60 = every step)
    assert [s["avatar"] for s in data["samples"]] == [s["avatar"] for s in result["samples"]]


@pytest.mark.ros
@pytest.mark.slow
def test_replay_of_a_sim_node_recording_reports_identical(ros_domain_id, tmp_path, capsys):
    # The node's recording starts at step 1 (no position for step 0): replay used to print
    # "DIFFERS from the recording from step None (max 0 m)" for a bit-for-bit replay.
    import ros_probe
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry

    rrd, log_path = tmp_path / "node.rrd", tmp_path / "sim.log"
    proc = ros_probe.start_sim(ros_domain_id, log_path, "-p", f"record.path:={rrd}")
    probe = ros_probe.Probe(ros_domain_id)
    try:
        odom = probe.listen("/avatar/odom", Odometry)
        assert probe.wait_for(lambda: len(odom) > 5), log_path.read_text()
        walk = Twist()
        walk.linear.x, walk.linear.y = 1.0, 1.0
        for _ in range(10):
            probe.publish("/cmd_vel", walk)
            probe.spin_for(0.05)
        probe.trigger("/rope/fire")  # a hit or a miss: either is recorded and replayed
        probe.publish("/cmd_vel", Twist())
        probe.spin_for(0.3)
    finally:
        probe.close()
        assert ros_probe.stop(proc) == 0, log_path.read_text()
    rec = replay_mod.read_recording(str(rrd))
    assert 0 not in rec.positions and len(rec.positions) > 20  # the node's shape of recording
    out, js = tmp_path / "replay.rrd", tmp_path / "replay.json"
    assert replay_mod.main([str(rrd), "--out", str(out), "--json", str(js)]) == 0
    err = capsys.readouterr().err
    assert "identical to the recording" in err and "DIFFERS" not in err, err
    data = json.loads(js.read_text())
    assert data["identical"] is True and data["compared_steps"] == len(rec.positions)
    assert replay_mod.read_recording(str(out)).positions.items() >= rec.positions.items()


def test_compare_names_what_differs():
    same = {1: (0.0, 1.0), 2: (0.5, 1.0)}
    assert replay_mod.compare({0: (0.0, 0.0), **same}, same)["identical"] is True
    moved = replay_mod.compare({1: (0.0, 1.0), 2: (0.5, 1.5)}, same)
    assert moved["identical"] is False and moved["first_divergent_step"] == 2
    assert moved["max_divergence"] == pytest.approx(0.5)
    assert "from step 2" in replay_mod.verdict(moved)
    short = replay_mod.compare({1: (0.0, 1.0)}, same)
    assert short["identical"] is False and short["unreplayed_steps"] == 1
    assert "not replayed" in replay_mod.verdict(short)
    empty = replay_mod.compare({0: (0.0, 0.0)}, {})
    assert empty["identical"] is False and "no avatar positions" in replay_mod.verdict(empty)


def test_replay_of_a_replay_is_identical_too(recorded, tmp_path):
    first, second = tmp_path / "r1.rrd", tmp_path / "r2.rrd"
    assert replay_mod.main([str(recorded[0]), "--out", str(first)]) == 0
    assert replay_mod.main([str(first), "--out", str(second)]) == 0
    assert replay_mod.read_recording(str(first)).positions == replay_mod.read_recording(str(second)).positions


def test_whatif_changes_the_trajectory_and_shows_the_original(recorded, tmp_path):
    path = recorded[0]
    out = tmp_path / "whatif.rrd"
    js = tmp_path / "whatif.json"
    assert replay_mod.main([str(path), "--set", "rope.type=rigid", "--set", "gravity=5",
                            "--out", str(out), "--json", str(js)]) == 0
    a = replay_mod.read_recording(str(path)).positions
    b = replay_mod.read_recording(str(out)).positions
    assert any(a[s] != b[s] for s in a if s in b)
    chunks = _chunks(out)
    assert "/world/original/path" in chunks and "/world/original/avatar" in chunks
    assert "/metrics/whatif/divergence" in chunks
    meta = json.loads(_column(chunks["/meta"], "TextDocument:text")[-1][0])
    assert meta["params"]["rope.type"] == "rigid" and meta["params"]["gravity"] == 5.0
    assert meta["overrides"] == {"rope.type": "rigid", "gravity": 5.0}
    data = json.loads(js.read_text())
    assert data["identical"] is False and data["max_divergence"] > 0.01
    kinds = [e["kind"] for e in data["events"] if e["kind"] == "rope_attached"]
    assert kinds and all(e["type"] == "rigid" for e in data["events"] if e["kind"] == "rope_attached")


def test_whatif_pins_the_parameter_against_recorded_changes(recorded, tmp_path):
    out = tmp_path / "pinned.json"
    assert replay_mod.main([str(recorded[0]), "--set", "rope.reel_speed=0.5", "--out",
                            str(tmp_path / "p.rrd"), "--json", str(out)]) == 0
    events = json.loads(out.read_text())["events"]
    assert not [e for e in events if e["kind"] == "param_changed" and e["name"] == "rope.reel_speed"]


@pytest.mark.parametrize("arg, needle", [
    ("rope.type=bogus", "must be one of"),
    ("gravity=abc", "expects a float"),
    ("physics.rate=1.5", "integer"),
    ("no.such=1", "unknown parameter"),
    ("gravity", "NAME=VALUE"),
    ("gravity=-1", "below the minimum"),
    ("level=x.tmx", "ROS node setting"),
])
def test_bad_set_exits_2_with_a_message(recorded, tmp_path, capsys, arg, needle):
    out = tmp_path / "bad.rrd"
    assert replay_mod.main([str(recorded[0]), "--set", arg, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "replay: error" in err and needle in err
    assert not out.exists()


def test_replay_of_a_non_recording_exits_2(tmp_path, capsys):
    junk = tmp_path / "junk.rrd"
    junk.write_bytes(b"not a recording")
    assert replay_mod.main([str(junk), "--out", str(tmp_path / "o.rrd")]) == 2
    assert "not a readable Rerun recording" in capsys.readouterr().err
    assert replay_mod.main([str(tmp_path / "missing.rrd"), "--out", str(tmp_path / "o.rrd")]) == 2


# --- demo and scenarios -----------------------------------------------------------------------------
def test_demo_records_one_file_with_every_rope_type(tmp_path, capsys):
    from rope_sim import demo

    out = tmp_path / "demo.rrd"
    assert demo.main(["--out", str(out)]) == 0
    printed = capsys.readouterr().out
    _assert_viewer_command_works_here(printed, out)
    names = replay_mod.read_recording(str(out)).recordings
    assert sorted(names) == ["demo_rigid", "demo_spring", "demo_straight"]
    results = json.loads((tmp_path / "demo.json").read_text())["runs"]
    by_name = {r["name"]: r for r in results}
    for kind in ("spring", "rigid", "straight"):
        r = by_name[f"demo_{kind}"]
        kinds = [e["kind"] for e in r["events"]]
        assert kinds.count("rope_attached") >= 1 and "rope_released" in kinds, (kind, kinds)
        assert all(e["type"] == kind for e in r["events"] if e["kind"] == "rope_attached")
        rec = replay_mod.read_recording(str(out), f"demo_{kind}")
        ys = [p[1] for p in rec.positions.values()]
        assert max(ys) > 3.0  # it left the floor: jumped and swung
        # walk, jump, fire, reel and release are all in the recorded commands
        cmds = list(rec.inputs.values())
        assert any(c["jump"] for c in cmds) and any(c["move"][1] < 0 for c in cmds)
        assert any(a[0] == "fire" for c in cmds for a in c["actions"])
        assert any(a[0] == "release" for c in cmds for a in c["actions"])
    assert "wrap" in [e["kind"] for e in by_name["demo_straight"]["events"]]
    # the demo's recordings replay exactly too
    assert replay_mod.main([str(out), "--recording", "demo_rigid", "--out", str(tmp_path / "r.rrd"),
                            "--json", str(tmp_path / "r.json")]) == 0
    assert json.loads((tmp_path / "r.json").read_text())["identical"] is True


def _assert_viewer_command_works_here(printed: str, out, cwd=None):
    """The demo's last line names a viewer this shell can start (from the folder it ran in)."""
    import shlex

    line = [ln for ln in printed.splitlines() if ln.startswith("open it with:")][-1]
    argv = shlex.split(line.split(":", 1)[1])
    assert argv[-1] == str(out)
    exe = argv[0]
    if os.sep in exe:
        assert os.access(os.path.join(cwd or os.getcwd(), exe), os.X_OK), line
    else:
        assert shutil.which(exe), f"{line!r}: {exe} is not on PATH"


def test_demo_viewer_command_works_from_the_repo_root_without_an_activated_venv(
        repo_root, monkeypatch, tmp_path):
    # `make demo` runs .venv/bin/python without putting .venv/bin on PATH.
    from rope_sim import demo

    monkeypatch.chdir(repo_root)
    monkeypatch.setenv("PATH", "/usr/bin:/bin")
    out = "artifacts/demo.rrd"
    cmd = demo.viewer_command(out)
    _assert_viewer_command_works_here(f"open it with:  {cmd}", out, str(repo_root))
    if Path(sys.prefix) == repo_root / ".venv":  # tools/setup.sh's environment
        assert cmd == ".venv/bin/rerun artifacts/demo.rrd"


@pytest.mark.parametrize("name", ["demo_spring", "demo_rigid", "demo_straight", "hang_still",
                                  "fire_rejected", "reel_climb"])
def test_example_scenarios_open_with_a_description(repo_root, name):
    path = repo_root / "scenarios" / f"{name}.yaml"
    assert path.read_text().startswith("description:")
    assert len(load_scenario(str(path)).description.split()) >= 10
