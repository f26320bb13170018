"""Bit-for-bit check for refactors of the core: does the simulation still give exactly the same numbers?

    .venv/bin/python tools/bitcheck.py record /tmp/ref.json   # on the code before the change
    .venv/bin/python tools/bitcheck.py check /tmp/ref.json    # after it (exit status 1 on a mismatch)
    .venv/bin/python tools/bitcheck.py check /tmp/ref.json peg  # only the cases whose name has "peg"

Hashes, with repr() of floats, the state after every frame (every body of the space: position,
velocity, angle, angular velocity; the rope's points, tension, rest length, passes, wraps; the
pending events) and the rope's points and tension after every substep, of: the rope scenes
(scenes.py), every scenario in scenarios/ (samples and events too), and every world-running test
function of tests/core/test_objects.py, test_straight_rope.py, test_world.py and
tests/core/test_ropes.py (crates, platforms, levers, reeling, a grounded avatar pulled by the
rope...), one case per parameter set. A test that fails is
recorded as such (its hash still covers the frames it ran). About a minute on a quiet machine.
"""
from __future__ import annotations

import hashlib
import inspect
import itertools
import json
import sys
import traceback
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# the test modules it replays: tests/core/ (and tests/ for those not moved into a folder yet)
sys.path[:0] = [str(REPO / "tests" / "core"), str(REPO / "tests")]

from rope_sim.core import world as W  # noqa: E402

_H = None


def _feed(*items):
    if _H is not None:
        _H.update(repr(items).encode())


def _state(world):
    for b in world.space.bodies:
        _feed(tuple(b.position), tuple(b.velocity), b.angle, b.angular_velocity)
    r = world.rope
    if r is not None:
        _feed(r.kind, r.points().tolist(), r.tension, getattr(r, "anchor_tension", None), r.rest_length,
              getattr(r, "passes", None), getattr(r, "wraps", None), getattr(r, "unwraps", None))
    _feed(world.t, [dict(e) for e in world._events])


_orig_frame = W.World._step_frame


def _frame(self):
    _orig_frame(self)
    _state(self)


W.World._step_frame = _frame


def _hook_substeps():
    """Also every rope substep: the benchmarks drive ropes without World._step_frame."""
    from rope_sim.core.ropes import ROPE_TYPES

    for cls in set(ROPE_TYPES.values()):
        def post(self, h, _orig=cls.post_substep):
            _orig(self, h)
            _feed(self.kind, h, self.points().tolist(), self.tension)
        cls.post_substep = post


_hook_substeps()


def case(name, fn):
    global _H
    _H = hashlib.sha256()
    try:
        out = fn()
        if out is not None:
            _feed(out)
        status = "ok"
    except Exception as e:  # noqa: BLE001
        status = "FAIL " + "".join(traceback.format_exception_only(type(e), e)).strip()[:200]
    digest = _H.hexdigest()
    _H = None
    return name, f"{digest} {status}"


def scene_cases():
    from rope_sim import scenes

    def pend(kind):
        def go():
            w = scenes.pendulum(kind)
            w.step(300)
        return go

    def hang_reel(kind):
        def go():
            w = scenes.hanging(kind)
            w.step(60)
            w.set_input(0, -1)
            w.step(90)
            w.set_input(0, 1)
            w.step(90)
        return go

    def peg(kind):
        def go():
            w = scenes.peg_pendulum(kind)
            w.step(400)
        return go

    for k in ("spring", "rigid", "straight"):
        yield f"scene.pendulum.{k}", pend(k)
        yield f"scene.hanging_reel.{k}", hang_reel(k)
        yield f"scene.peg.{k}", peg(k)


def scenario_cases():
    from rope_sim.core.scenario import load_scenario, run

    for p in sorted((REPO / "scenarios").glob("*.yaml")):
        def go(p=p):
            out = run(load_scenario(str(p)))
            return [out["samples"], out["events"]]
        yield f"scenario.{p.stem}", go


def test_cases():
    from pytest import MonkeyPatch

    for modname in ("test_objects", "test_straight_rope", "test_ropes", "test_world"):
        mod = __import__(modname)
        for name, fn in sorted(vars(mod).items()):
            if not name.startswith("test_") or not callable(fn):
                continue
            marks = [m for m in getattr(fn, "pytestmark", []) if m.name == "parametrize"]
            if any(m.name in ("skip", "slow") for m in getattr(fn, "pytestmark", [])):
                continue
            grids = []
            for m in marks:
                names = [s.strip() for s in m.args[0].split(",")] if isinstance(m.args[0], str) else list(m.args[0])
                vals = [v if len(names) > 1 else (v,) for v in m.args[1]]
                vals = [tuple(getattr(v, "values", v)) for v in vals]
                grids.append([dict(zip(names, v)) for v in vals])
            params = inspect.signature(fn).parameters
            for combo in itertools.product(*grids) if grids else [()]:
                kw = {}
                for d in combo:
                    kw.update(d)
                extra = [p for p in params if p not in kw]
                if extra and extra != ["monkeypatch"]:
                    continue

                def go(fn=fn, kw=kw, extra=extra):
                    mp = MonkeyPatch()
                    try:
                        if extra:
                            kw = {**kw, "monkeypatch": mp}
                        fn(**kw)
                    finally:
                        mp.undo()
                yield f"{modname}.{name}[{','.join(map(str, kw.values()))}]", go


def main():
    if len(sys.argv) < 3 or sys.argv[1] not in ("record", "check"):
        sys.exit(__doc__)
    mode, path = sys.argv[1], Path(sys.argv[2])
    only = sys.argv[3] if len(sys.argv) > 3 else ""
    results = {}
    for gen in (scene_cases, scenario_cases, test_cases):
        for name, fn in gen():
            if only and only not in name:
                continue
            n, h = case(name, fn)
            results[n] = h
            print(n, h, flush=True)
    if mode == "record":
        path.write_text(json.dumps(results, indent=1, sort_keys=True))
        print(f"recorded {len(results)} cases")
        return
    ref = json.loads(path.read_text())
    bad = [n for n in results if ref.get(n) != results[n]]
    missing = [n for n in ref if n not in results and (not only or only in n)]
    for n in bad:
        print("MISMATCH", n, ref.get(n), "->", results[n])
    print(f"checked {len(results)} cases: {len(bad)} mismatches, {len(missing)} missing")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
