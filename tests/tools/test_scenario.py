"""The scenario runner: the README example, determinism, and every bad-input path (bad ``params`` and
``set`` values: core/test_param_validation.py)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from rope_sim.core.scenario import ScenarioError, load_scenario, parse_scenario, run

REPO = Path(__file__).resolve().parents[2]
LEVEL = REPO / "levels" / "default.tmx"

README_EXAMPLE = f"""
level: {LEVEL}
duration: 8.0
params: {{gravity: 9.81, rope.type: rigid}}
avatar_start: [14.0, 0.94]
inputs:
  - {{t: 0.0, move: [1, 0]}}
  - {{t: 0.5, move: [0, 0], jump: true}}
  - {{t: 1.0, move: [0, 1], fire: true}}
  - {{t: 1.1, move: [0, 0]}}
  - {{t: 4.0, release: true}}
sample_rate: 60
"""


def write(tmp_path, text, name="s.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "rope_sim.scenario", *map(str, args)],
                          capture_output=True, text=True, cwd=REPO)


def test_readme_example_walks_jumps_and_fires(tmp_path):
    out = tmp_path / "r.json"
    proc = run_cli(write(tmp_path, README_EXAMPLE), "--out", out)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(out.read_text())
    samples = result["samples"]
    assert result["params"]["rope.type"] == "rigid"
    assert len(samples) == 8 * 60 + 1
    by_t = {round(s["t"], 4): s for s in samples}
    walk = by_t[0.4]["avatar"]
    assert walk["vx"] == pytest.approx(5.0) and walk["on_ground"] and walk["facing"] == 1
    assert by_t[0.6]["avatar"]["vy"] > 4.0 and not by_t[0.6]["avatar"]["on_ground"]  # jumped
    assert by_t[0.6]["avatar"]["vx"] == pytest.approx(5.0, abs=0.5)  # kept its run-up speed
    kinds = [e["kind"] for e in result["events"]]
    assert kinds[:1] == ["rope_attached"] and "rope_released" in kinds
    attached = result["events"][0]
    assert attached["t"] == pytest.approx(1.0) and attached["anchor"][1] == pytest.approx(15.04)
    assert by_t[2.0]["rope"]["type"] == "rigid" and by_t[2.0]["rope"]["points"][0] == attached["anchor"]
    assert by_t[5.0]["rope"] is None
    assert set(result["summary"]) >= {"steps", "wall_seconds"}


def test_same_file_gives_bit_identical_samples_and_events(tmp_path):
    path = write(tmp_path, README_EXAMPLE.replace("rigid", "spring"))
    a, b = run(load_scenario(str(path))), run(load_scenario(str(path)))
    assert json.dumps(a["samples"]) == json.dumps(b["samples"])
    assert json.dumps(a["events"]) == json.dumps(b["events"])


def test_rope_at_start_and_parameter_changes_mid_run(tmp_path):
    text = f"""
level: {LEVEL}
duration: 2.0
avatar_start: [19.0, 10.0]
rope_at_start: {{anchor: [16.0, 15.04]}}
inputs:
  - {{t: 1.0, set: {{gravity: 3.0}}}}
"""
    result = run(load_scenario(str(write(tmp_path, text))))
    assert result["samples"][0]["rope"] is not None
    assert result["events"][0]["kind"] == "rope_attached"
    changes = [e for e in result["events"] if e["kind"] == "param_changed"]
    assert changes == [{"t": pytest.approx(1.0), "kind": "param_changed", "name": "gravity", "value": 3.0}]


BAD = [
    ("nonsense: 1\n", "nonsense"),
    ("!duration: 1\n", "level"),
    ("level: x.tmx\n", "duration"),
    ("duration: -1\n", "duration"),
    ("duration: .nan\n", "duration"),
    ("duration: 1e9\n", "duration"),
    ("duration: 1\navatar_start: [1]\n", "avatar_start"),
    ("duration: 1\navatar_start: [a, 1]\n", "avatar_start[0]"),
    ("duration: 1\nrope_at_start: {anchor: [1, 2], x: 1}\n", "rope_at_start"),
    ("duration: 1\ninputs: {t: 1}\n", "inputs"),
    ("duration: 1\ninputs: [{move: [1, 0]}]\n", "inputs[0].t"),
    ("duration: 1\ninputs: [{t: 0, move: [2, 0]}]\n", "inputs[0].move"),
    ("duration: 1\ninputs: [{t: 0, move: [true, 0]}]\n", "inputs[0].move"),
    ("duration: 1\ninputs: [{t: 0, jump: 1}]\n", "inputs[0].jump"),
    ("duration: 1\ninputs: [{t: 0, fly: true}]\n", "inputs[0].fly"),
    ("duration: 1\ninputs: [{t: 1}, {t: 0.5}]\n", "inputs[1].t"),
    ("duration: 1\nsample_rate: 0\n", "sample_rate"),
]


@pytest.mark.parametrize("body,field", BAD)
def test_bad_scenarios_name_the_field_and_write_nothing(tmp_path, body, field):
    # "!" marks a body without a level on purpose
    if body.startswith("!"):
        text = body[1:]
    else:
        text = body if body.startswith(("level", "nonsense")) else f"level: {LEVEL}\n{body}"
    path = write(tmp_path, text)
    out = tmp_path / "r.json"
    proc = run_cli(path, "--out", out)
    assert proc.returncode == 2
    assert str(path) in proc.stderr and f"'{field}'" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


@pytest.mark.parametrize("text,needle", [
    ("level: [unclosed\n", "not valid YAML"),
    ("- just\n- a list\n", "a YAML mapping"),
    ("level: missing.tmx\nduration: 1\n", "missing.tmx"),
    (f"level: {LEVEL}\nduration: 1\nrope_at_start: {{anchor: [16.0, 12.0]}}\n", "not on a block"),
])
def test_broken_files_fail_cleanly(tmp_path, text, needle):
    path = write(tmp_path, text)
    proc = run_cli(path, "--out", tmp_path / "r.json")
    assert proc.returncode == 2 and needle in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "r.json").exists()


def test_not_utf8(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_bytes(b"level: \xff\xfe\n")
    with pytest.raises(ScenarioError, match="UTF-8"):
        load_scenario(str(path))


def test_level_relative_to_the_scenario_file(tmp_path):
    scn = parse_scenario({"level": "../levels/default.tmx", "duration": 1}, str(REPO / "scenarios" / "x.yaml"))
    assert Path(scn.level_path) == LEVEL


def test_every_shipped_scenario_validates():
    files = sorted((REPO / "scenarios").glob("*.yaml"))
    for f in files:
        scn = load_scenario(str(f))
        assert scn.description, f"{f.name} has no description"
