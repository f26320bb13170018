"""One sweep run, as a worker executes it: the scenario runner's ``run`` plus the physics figures.

The worker may be another machine: the task carries the level's bytes, and the level is
written to a cache folder there when the spec's level path is missing or differs.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile

from ..core.scenario import Observer, parse_scenario, run
from .runner import check_deadline

FAULTS = ("rope_fault", "avatar_fault", "object_fault")


class Figures(Observer):
    """Per-step extremes of the run (finer than the samples) and the run's time limit."""

    def on_start(self, world, scenario) -> None:
        self.e0 = world.energy()
        self.emax = self.e0
        self.stretch = 0.0
        self.tension = 0.0
        self._take(world)

    def _take(self, world) -> None:
        e = world.energy()
        self.emax = max(self.emax, e) if math.isfinite(e) else math.inf
        rope = world.rope
        if rope is not None:
            rest = rope.rest_length
            if rest > 0:
                self.stretch = max(self.stretch, rope.length / rest - 1.0)
            self.tension = max(self.tension, float(rope.tension))

    def on_step(self, world, events) -> None:
        self._take(world)
        check_deadline()

    def on_end(self, world) -> None:
        self.e1 = world.energy()


def _level_file(path: str, data: bytes) -> str:
    digest = hashlib.sha256(data).hexdigest()
    try:
        with open(path, "rb") as f:
            if hashlib.sha256(f.read()).hexdigest() == digest:
                return path
    except OSError:
        pass
    folder = os.path.join(tempfile.gettempdir(), "rope_sim_sweep", digest[:16])
    os.makedirs(folder, exist_ok=True)
    local = os.path.join(folder, os.path.basename(path))
    if not os.path.exists(local):
        tmp = f"{local}.{os.getpid()}.tmp"
        with open(tmp, "wb") as f:
            f.write(data)
        os.replace(tmp, local)
    return local


def figures(fig: Figures, result: dict) -> dict:
    events = result["events"]
    kinds: dict[str, int] = {}
    for e in events:
        kinds[e["kind"]] = kinds.get(e["kind"], 0) + 1
    last = result["samples"][-1]
    av = last["avatar"]
    return {"max_stretch": fig.stretch, "peak_tension": fig.tension,
            "energy_start": fig.e0, "energy_change": fig.e1 - fig.e0, "energy_max_growth": fig.emax - fig.e0,
            "events": len(events), "event_kinds": ";".join(f"{k}:{n}" for k, n in sorted(kinds.items())),
            "fault": any(k in kinds for k in FAULTS),
            "final_x": av["x"], "final_y": av["y"], "final_vx": av["vx"], "final_vy": av["vy"],
            "final_on_ground": av["on_ground"], "final_rope": (last["rope"] or {}).get("type", "")}


def run_scenario(task: dict) -> dict:
    """The worker's job: the scenario runner's result + "figures" encoded as JSON here (a parent
    serving many workers must not spend its time encoding), the figures and summary again for
    the table, and the .rrd's bytes when recording."""
    data = dict(task["data"])
    data["level"] = _level_file(task["level_path"], task["level_bytes"])
    scn = parse_scenario(data, task["scenario_path"])
    fig = Figures()
    observers = [fig]
    rrd_path = None
    if task.get("record"):
        from ..adapters.rerun_log import RerunObserver

        fd, rrd_path = tempfile.mkstemp(suffix=".rrd", prefix="rope_sim_sweep_")
        os.close(fd)
        observers.append(RerunObserver.to_file(rrd_path, name=task["id"]))
    try:
        result = run(scn, observers)
        rrd = None
        if rrd_path:
            with open(rrd_path, "rb") as f:
                rrd = f.read()
    finally:
        if rrd_path:
            os.unlink(rrd_path)
    result["scenario"] = task["scenario_path"]
    result["level"] = task["level_path"]
    result["figures"] = figures(fig, result)
    from .ident import machine

    return {"json": json.dumps(result, allow_nan=True), "figures": result["figures"], "summary": result["summary"],
            "rrd": rrd, "machine": machine()}
