"""Accuracy: work-precision diagrams of each rope model against references outside the code.

Each case is a scene, a reference and an error measure. Every engine (our model, the seed's
explicit springs in our core, the pymunk and Box2D baselines) runs the same scene over a sweep
of solver settings; each run gives one point (wall seconds per simulated second, error). The
Pareto front of each engine is marked and our front is compared with each baseline's
(``report.compare_fronts``).

Cases (geometry shared with the tests through ``rope_sim.scenes``; damping 0 unless stated):

- ``period``: 6 m rope, 5 kg avatar, 0.05 kg rope, released at 60 deg. Reference: the exact
  large-amplitude period 4·sqrt(L/g)·K(sin(θ0/2)), with L the equivalent length
  Σm r² / Σm r of the point masses (the avatar and the rope's lumped points on a straight rod;
  the 0.05 kg rope shortens it by 0.08 %). Spring rope at EA = 1e6 N (its elasticity changes
  the period by ~3e-5, the floor of this reference for that model), straight rope at 1e8. Each
  engine's straight rope is judged against its own model: ours and the seed's (one elastic line
  of EA to the avatar) against the elastic pendulum of that EA (``elastic_pendulum``: the point
  mass on a massless spring of stiffness EA/L, integrated by scipy to 1e-11), the PinJoint and
  Box2D joints against the rigid pendulum.
- ``stretch``: the same runs; the largest relative stretch of the inextensible models (rigid;
  the joints standing in for the straight rope), reference 0; for the elastic straight ropes the
  largest |stretch(t) − T(t)/EA| against the elastic pendulum's own strain at the same times.
- ``hooke``: spring rope (EA 2e4) hanging, started on its exact static equilibrium
  (scenes.hooke_stretch, per segment); error = |mean stretch over 3 s − Hooke| / Hooke.
- ``mode``: spring rope (EA 2e4) hanging, released at rest at its rest length: it oscillates
  axially about the equilibrium. Reference: the fundamental of the discrete chain's axial motion,
  the lowest generalised eigenvalue of (K, M) (numpy/scipy); error = |f − f_ref| / f_ref with f
  from the zero crossings of the avatar's height about its mean over 3 s.
- ``catenary``: a chain hung between two fixed points (scenes.pinned_chain; the avatar end is
  kinematic), 6 m between (20, 25) and (25, 24), started on the exact discrete (elastic)
  catenary solved with scipy; error = largest deviation of a point's mean position from it,
  relative to the sag. Spring (EA 2e4) and rigid models.
- ``energy``: undamped 60° swing for 60 s (defaults, rope.damping 0); error = largest
  |E(t) − E(0)| relative to the swing's energy M·g·L·(1 − cos θ0). Energy is computed the same
  way for every engine, from positions alone (``energy.EnergySampler``: velocities by the central
  difference of the positions one substep before and after, gravity and the elastic energy of
  each segment from the positions), so no engine's position/velocity staggering counts as error;
  E(0) is that of the release at rest.
- ``wrap_height`` / ``wrap_length``: straight rope (EA 1e8, damping 0), released at 50° to the
  left of a peg (scenes.peg_pendulum): it wraps the peg, swings up, unwraps and swings back.
  Errors: largest |turning height − release height| / L, and largest |polyline length − L| / L.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from functools import lru_cache

from .. import scenes
from . import baselines as B
from . import report as R
from .energy import EnergySampler

ANCHOR = complex(*scenes.ANCHOR)
L, M, MR, THETA = 6.0, 5.0, 0.05, 60.0

# --- solver settings swept per engine: (rate, substeps, iterations) ----------------------------
def default_settings() -> tuple:
    """(physics.rate, physics.substeps, physics.iterations) from the parameter table."""
    from ..core.params import core_defaults

    d = core_defaults()
    return (d["physics.rate"], d["physics.substeps"], d["physics.iterations"])


DEFAULT_SETTINGS = default_settings()
OURS = [(60, 1, 10), (60, 2, 10), (60, 2, 30), (60, 4, 30), (60, 4, 10), (60, 8, 10), (60, 16, 10), (60, 4, 1),
        (60, 4, 2), (60, 4, 4), (60, 8, 2), (30, 4, 10), (120, 4, 10), (240, 4, 10), (120, 1, 10), (240, 2, 10)]
if DEFAULT_SETTINGS not in OURS:
    OURS.insert(0, DEFAULT_SETTINGS)
OURS_QUICK = list(dict.fromkeys([DEFAULT_SETTINGS, (60, 8, 10)]))
EXPLICIT = [(60, 4, 10), (60, 64, 10), (240, 64, 10), (1000, 8, 10), (1000, 16, 10), (1000, 64, 10)]
PYMUNK = [(60, 1, 10), (60, 1, 30), (60, 1, 100), (60, 4, 10), (60, 16, 10), (240, 4, 10), (240, 16, 10),
          (240, 64, 10), (1000, 16, 10)]
SPRINGS = [(60, 1, 10), (60, 4, 10), (60, 16, 10), (60, 64, 10), (240, 64, 10), (1000, 16, 10),
           (1000, 64, 10)]
BOX2D = [(60, 1, 8), (60, 1, 30), (60, 4, 8), (60, 16, 8), (240, 4, 8), (240, 16, 8), (240, 64, 8)]
QUICK_BASE = [(60, 1, 10), (60, 16, 10)]

SWEEPS = {"ours": OURS, "explicit": EXPLICIT, "pymunk-pin": PYMUNK, "pymunk-spring": SPRINGS,
          "box2d": BOX2D, "box2d-soft": BOX2D, "seed-straight": SPRINGS}
# the 60 s energy runs use shorter sweeps
ENERGY_SWEEPS = {"ours": list(dict.fromkeys([(60, 1, 10), (60, 2, 30), (60, 4, 30), DEFAULT_SETTINGS, (60, 16, 10),
                                              (240, 4, 10)])),
                 "explicit": [(60, 4, 10), (1000, 8, 10)],
                 "pymunk-pin": [(60, 1, 10), (60, 4, 10), (240, 16, 10), (240, 64, 10)],
                 "pymunk-spring": [(60, 1, 10), (60, 16, 10), (1000, 16, 10)],
                 "box2d": [(60, 1, 8), (60, 4, 8), (240, 16, 8)],
                 "box2d-soft": [(60, 1, 8), (60, 4, 8), (240, 16, 8)],
                 "seed-straight": [(60, 1, 10), (60, 4, 10), (240, 16, 10)]}


def settings_params(s) -> dict:
    rate, sub, it = s
    return {"physics.rate": rate, "physics.substeps": sub, "physics.iterations": it}


def settings_dict(s) -> dict:
    return {"rate": s[0], "substeps": s[1], "iterations": s[2]}


# --------------------------------------------------------------------------------------------
# references
def pendulum_reference(model: str, segments: int) -> float:
    """Exact period of the rigid-rod equivalent of the lumped chain (point masses on a rod)."""
    if model == "straight":
        leq = L
    else:
        m = MR / segments
        r = L * np.arange(1, segments) / segments
        leq = (M * L * L + m * np.sum(r * r)) / (M * L + m * np.sum(r))
    return scenes.exact_period(leq, 9.81, THETA)


ELASTIC_STRAIGHT = ("ours", "seed-straight")  # engines whose straight rope is an elastic line of EA


@lru_cache(maxsize=4)
def elastic_pendulum(length: float, mass: float, stiffness: float, angle_deg: float, seconds: float,
                     gravity: float = 9.81):
    """The elastic pendulum: a point mass on a massless spring (k = EA/L, rest L) from the anchor,
    released at rest at ``angle_deg`` on its rest length. Returns (period, strain) with the period
    the mean of the intervals between downward crossings of the vertical (the measure of
    ``scenes.measured_period``) over ``seconds``, and strain(t) = r(t)/L − 1 (vectorised)."""
    from scipy.integrate import solve_ivp

    k = stiffness / length
    th = math.radians(angle_deg)

    def f(t, s):
        x, y, vx, vy = s
        r = math.hypot(x, y)
        a = -k * (r - length) / (mass * r)
        return (vx, vy, a * x, a * y - gravity)

    def crossing(t, s):
        return s[0]

    crossing.direction = -1
    sol = solve_ivp(f, (0.0, seconds), [length * math.sin(th), -length * math.cos(th), 0.0, 0.0], method="DOP853",
                    rtol=1e-11, atol=1e-13, events=crossing, dense_output=True)
    tc = sol.t_events[0]
    period = float(np.mean(np.diff(tc))) if len(tc) > 1 else math.nan

    def strain(t):
        x, y = sol.sol(np.asarray(t, dtype=float))[:2]
        return np.hypot(x, y) / length - 1.0

    return period, strain


def hooke_positions(length, segments, avatar_mass, rope_mass, stiffness, gravity=9.81):
    """Node heights below the anchor of a hanging chain at its static equilibrium (Hooke per segment)."""
    m = rope_mass / segments
    seg = length / segments
    below = np.arange(segments - 1, -1, -1)
    tension = gravity * (avatar_mass + m * below)
    ext = seg * (1 + tension / stiffness)
    return np.concatenate(([0.0], -np.cumsum(ext)))


def axial_fundamental(rest, node_mass, end_mass, stiffness) -> float:
    """Lowest natural frequency (Hz) of a chain's axial motion, top fixed: K v = ω² M v."""
    from scipy.linalg import eigh

    k = stiffness / np.asarray(rest)
    n = len(k)
    K = np.zeros((n, n))
    for j in range(n):  # spring j joins node j (0 = anchor) and node j + 1
        a, b = j - 1, j  # unknowns are nodes 1..n -> indices 0..n-1
        K[b, b] += k[j]
        if a >= 0:
            K[a, a] += k[j]
            K[a, b] -= k[j]
            K[b, a] -= k[j]
    Mm = np.diag(np.concatenate((np.full(n - 1, node_mass), [end_mass])))
    w2 = eigh(K, Mm, eigvals_only=True)
    return float(math.sqrt(w2[0]) / (2 * math.pi))


def discrete_catenary(a: complex, b: complex, rest, node_mass, stiffness=math.inf, gravity=9.81):
    """Static equilibrium of a chain of point masses between fixed a and b (interior nodes loaded).

    Segment j carries the force F_j = F_1 + (j − 1)·m·g·ŷ (force balance of the nodes above
    it); its stretched length is l_j·(1 + |F_j|/EA). Solves for F_1 so that the last node lands
    on b (scipy least_squares). Returns the node positions (n + 1,) complex.
    """
    from scipy.optimize import least_squares

    rest = np.asarray(rest, dtype=float)
    n = len(rest)
    w = node_mass * gravity

    def shape(f1):
        F = complex(f1[0], f1[1]) + 1j * w * np.arange(n)
        T = np.abs(F)
        ext = rest * (1 + T / stiffness) if math.isfinite(stiffness) else rest
        return a + np.concatenate(([0], np.cumsum(ext * F / T)))

    def resid(f1):
        e = shape(f1)[-1] - b
        return [e.real, e.imag]

    span = b - a
    guess = (w * n * 0.5 * np.sign(span.real or 1.0), -w * n * 0.5)
    sol = least_squares(resid, guess, xtol=1e-15, ftol=1e-15, gtol=1e-15)
    z = shape(sol.x)
    assert abs(z[-1] - b) < 1e-9, "catenary solve did not converge"
    return z


# --------------------------------------------------------------------------------------------
@dataclass
class Case:
    name: str
    models: tuple
    seconds: float
    quick_seconds: float
    metric: str  # human description of the error
    extra: dict = field(default_factory=dict)


CASES = {
    "period": Case("period", ("spring", "rigid", "straight"), 12.0, 7.0, "|T/T_exact − 1|"),
    "hooke": Case("hooke", ("spring",), 3.0, 1.0, "|mean stretch/Hooke − 1|"),
    "mode": Case("mode", ("spring",), 3.0, 1.5, "|f/f_exact − 1| (axial fundamental)"),
    "catenary": Case("catenary", ("spring", "rigid"), 3.0, 1.0, "max |mean point − catenary| / sag"),
    "energy": Case("energy", ("spring", "rigid", "straight"), 60.0, 10.0, "max |E − E0| / (M g L (1 − cos θ0))"),
    "wrap": Case("wrap", ("straight",), 8.0, 8.0, "max |turn height − release height| / L"),
}
# metrics derived from the same runs
DERIVED = {"period": ("stretch", "max |length/rest − 1 − its model's T/EA|", ("rigid", "straight")),
           "wrap": ("wrap_length", "max |polyline length − L| / L", ("straight",))}


def case_params(case: str, model: str) -> dict:
    p = {"avatar.mass": M, "rope.mass": MR, "rope.damping": 0.0}
    if case == "period":
        p["rope.stiffness"] = {"spring": 1e6, "rigid": 2e4, "straight": 1e8}[model]
    elif case == "wrap":
        p["rope.stiffness"] = 1e8
    return p


class _Probe:
    """Collects what a case's error needs during a run."""

    def __init__(self, case: str, model: str, sim, every: int = 1):
        self.case, self.model, self.sim = case, model, sim
        self.t, self.y, self.x, self.stretch, self.energy, self.length = [], [], [], [], [], []
        self.pts = None
        self.npts = 0
        self.every = every
        self.sampler = EnergySampler(sim, every) if case == "energy" else None
        if self.sampler is not None:  # the sampler's list: the error reads probe.energy
            self.energy = self.sampler.energy
        self.e0 = self.sampler.e0 if self.sampler is not None else None
        # the release height: before the first frame (after it the avatar has already dropped
        # along its arc, 1.2 mm at 60 Hz x 2 substeps, which the first frame's sample counted)
        self.y_release = sim.end().imag if case == "wrap" else None

    def __call__(self, sim, f):
        c = self.case
        if c in ("period", "mode", "wrap"):
            z = sim.end()
            self.x.append(z.real)
            self.y.append(z.imag)
        if c == "period" or c == "wrap":
            p = sim.points()
            ln = float(np.sum(np.abs(np.diff(p))))
            self.length.append(ln)
            self.stretch.append(ln / sim.rest_length - 1.0)
        elif c in ("hooke", "catenary"):
            p = sim.points()
            self.pts = p if self.pts is None else self.pts + p
            self.npts += 1

    def substep_hook(self, f: int):
        """Frames the energy case samples substep by substep (EnergySampler), else None."""
        return self.sampler.substep_hook(f) if self.sampler is not None else None


def _core(case: str, model: str, s, explicit: bool = False):
    params = {**case_params(case, model), **settings_params(s)}
    if explicit:
        params["rope.spring_method"] = "explicit"
    if case in ("period", "energy"):
        w = scenes.pendulum(model, L, THETA, params)
    elif case in ("hooke", "mode"):
        w = scenes.hanging(model, L, params)
    elif case == "catenary":
        w = scenes.pinned_chain(model, CATENARY_END, L, params)
    elif case == "wrap":
        w = scenes.peg_pendulum(model, L, -50.0, params)
    else:
        raise KeyError(case)
    return w


CATENARY_END = (25.0, 24.0)
CASE_ENGINES = {"wrap": ("seed-straight",)}  # only the seed's straight rope wraps


def _initial_state(case: str, model: str, rest, node_mass, stiffness):
    """Node positions (anchor .. end) the case starts from, and the reference data."""
    n = len(rest)
    if case in ("period", "energy"):
        th = math.radians(THETA)
        end = ANCHOR + L * complex(math.sin(th), -math.cos(th))
        return B.chain_geometry(ANCHOR, end, n)[0], None
    if case == "mode":
        return ANCHOR - 1j * np.concatenate(([0], np.cumsum(rest))), None
    if case == "hooke":
        y = hooke_positions(L, n, M, MR, stiffness)
        return ANCHOR + 1j * y, None
    if case == "catenary":
        z = discrete_catenary(ANCHOR, complex(*CATENARY_END), rest, node_mass,
                              stiffness if model == "spring" else math.inf)
        return z, z
    raise KeyError(case)


def _place(world, z) -> None:
    """Put a core world's rope points (and a dynamic avatar) on positions z, at rest."""
    rope = world.rope
    for b, p in zip(rope.bodies, z[1:-1]):
        b.position = (p.real, p.imag)
        b.velocity = (0.0, 0.0)
    av = world.avatar.body
    av.position = (z[-1].real, z[-1].imag)
    av.velocity = (0.0, 0.0)
    rope._x = np.array(z, dtype=complex)


def build(case: str, model: str, engine: str, s):
    """A Sim of ``engine`` for ``case`` / ``model`` at settings ``s``, plus its start positions."""
    if engine in ("ours", "explicit"):
        w = _core(case, model, s, explicit=engine == "explicit")
        # like with like: stepped in a bare loop, as the bare-space baselines are (CoreSim docs)
        sim = B.CoreSim(w, pinned_end=case == "catenary", bare=True)
        sim.events = []
        if model != "straight" and case in ("hooke", "catenary"):
            z0, _ = _initial_state(case, model, w.rope.rest, w.rope.node_mass, w.params["rope.stiffness"])
            _place(w, z0)
        return sim
    params = case_params(case, model)
    stiffness = params.get("rope.stiffness", 2e4)
    bounds = (-1.0, -1.0, scenes.BOX_W + 1.0, scenes.BOX_H + 1.0)
    if engine == "seed-straight":
        th = math.radians(-50.0 if case == "wrap" else THETA)
        start = (ANCHOR.real + L * math.sin(th), ANCHOR.imag - L * math.cos(th))
        level = scenes.open_box([scenes.PEG_TILE] if case == "wrap" else None)
        rate, sub, it = s
        return B.SeedStraight(level, scenes.ANCHOR, start, L, M, stiffness, 0.0, rate, sub, it, bounds=bounds)
    n = 1 if model == "straight" else int(round(L / 0.25))
    rest = np.full(n, L / n)
    node_mass = MR / n
    z0, _ = _initial_state(case, model, rest, node_mass, stiffness)
    return B.make_chain(engine, z0, rest, node_mass, M, settings_dict(s), stiffness, 0.0,
                        end_fixed=case == "catenary", bounds=bounds)


def _turning_heights(y: np.ndarray, skip: int) -> np.ndarray:
    d = np.diff(y)
    idx = np.where((d[:-1] > 0) & (d[1:] <= 0))[0] + 1
    idx = idx[idx > skip]
    return y[idx]


def errors(case: str, model: str, engine: str, sim, probe: _Probe) -> dict:
    """The case's error (and derived errors) of a finished run."""
    out: dict[str, Any] = {}
    if case == "period":
        n = 1 if model == "straight" else int(round(L / 0.25))
        elastic = model == "straight" and engine in ELASTIC_STRAIGHT
        if elastic:  # its own model: the elastic pendulum of its EA
            tref, strain = elastic_pendulum(L, M, case_params(case, model)["rope.stiffness"], THETA,
                                            CASES["period"].seconds)
        else:
            tref = pendulum_reference(model, n)
        T = scenes.measured_period(np.array(probe.x) - ANCHOR.real, sim.dt)
        out["error"] = abs(T / tref - 1.0) if math.isfinite(T) else math.inf
        out["value"], out["reference"] = T, tref
        if model in ("rigid", "straight"):
            st = np.array(probe.stretch)
            if elastic:  # stretch against T/EA: the elastic pendulum's strain at the same times
                st = st - strain(sim.dt * np.arange(1, len(st) + 1))
            out["stretch"] = float(np.max(np.abs(st)))
    elif case == "hooke":
        n = len(sim.world.rope.rest) if engine in ("ours", "explicit") else int(round(L / 0.25))
        ref = scenes.hooke_stretch(L, M, MR, 2e4, 9.81, n)
        mean = probe.pts / probe.npts
        stretch = abs(mean[-1] - mean[0]) - L
        out["error"], out["value"], out["reference"] = abs(stretch / ref - 1.0), stretch, ref
    elif case == "mode":
        n = int(round(L / 0.25))
        rest = np.full(n, L / n)
        fref = axial_fundamental(rest, MR / n, M, 2e4)
        y = np.array(probe.y)
        T = scenes.measured_period(y - y.mean(), sim.dt)
        f = 1.0 / T if math.isfinite(T) and T > 0 else math.nan
        out["error"] = abs(f / fref - 1.0) if math.isfinite(f) else math.inf
        out["value"], out["reference"] = f, fref
    elif case == "catenary":
        n = int(round(L / 0.25))
        rest = np.full(n, L / n)
        ref = discrete_catenary(ANCHOR, complex(*CATENARY_END), rest, MR / n, 2e4 if model == "spring" else math.inf)
        chord = ANCHOR + (complex(*CATENARY_END) - ANCHOR) * np.linspace(0, 1, n + 1)
        sag = float(np.max(np.abs(ref - chord)))
        mean = probe.pts / probe.npts
        out["error"] = float(np.max(np.abs(mean - ref))) / sag
        out["value"], out["reference"] = float(np.max(np.abs(mean - ref))), sag
    elif case == "energy":
        e = np.array(probe.energy)
        e0 = probe.e0
        scale = M * 9.81 * L * (1 - math.cos(math.radians(THETA)))
        out["error"] = float(np.max(np.abs(e - e0))) / scale if len(e) else math.inf
        out["value"], out["reference"] = float(e[-1] - e0) / scale if len(e) else math.nan, 0.0
    elif case == "wrap":
        y = np.array(probe.y)
        y0 = probe.y_release
        turns = _turning_heights(y, int(0.5 / sim.dt))
        if engine in ("ours", "explicit"):
            kinds = [e["kind"] for e in sim.events]
            wraps, unwraps = kinds.count("wrap"), kinds.count("unwrap")
        else:
            wraps, unwraps = sim.wraps, sim.unwraps
        ok = wraps >= 1 and unwraps >= 1 and len(turns) >= 2
        out["error"] = float(np.max(np.abs(turns - y0))) / L if ok else math.inf
        out["wrap_length"] = float(np.max(np.abs(np.array(probe.length) - L))) / L if ok else math.inf
        out["value"], out["reference"] = (float(turns[0]) if len(turns) else math.nan), float(y0)
        out["wraps"], out["unwraps"] = wraps, unwraps
    return out


class _Events:
    """CoreSim.check pops the world's events; keep the wrap events for the error."""

    def __init__(self, sim):
        self.sim = sim
        orig = sim.world.pop_events

        def pop():
            ev = orig()
            sim.events.extend(ev)
            return ev

        sim.world.pop_events = pop


def run_one(case: str, model: str, engine: str, s, quick: bool) -> dict:
    c = CASES[case]
    seconds = c.quick_seconds if quick else c.seconds
    sim = build(case, model, engine, s)
    if isinstance(sim, B.CoreSim):
        _Events(sim)
    probe = _Probe(case, model, sim, every=6)
    check_every = 1 if isinstance(sim, B.CoreSim) else 10
    t0 = time.perf_counter()
    run = R.timed_run(sim, seconds, probe, check_every=check_every)
    row = {"wall": time.perf_counter() - t0, "case": case, "model": model, "engine": engine,
           "rate": s[0], "substeps": s[1], "iterations": s[2], "seconds": seconds, "cost": run.cost,
           "failed": run.failed or ""}
    if run.failed:
        row["error"] = math.inf
        row["fail_t"] = run.fail_t
    else:
        row.update(errors(case, model, engine, sim, probe))
    return row


def plan(quick: bool, cases=None) -> list[tuple]:
    jobs = []
    for name in cases or CASES:
        c = CASES[name]
        for model in c.models:
            engines = ["ours"] + list(CASE_ENGINES.get(name, B.BASELINES[model]))
            for eng in engines:
                if quick:
                    if eng != "ours" and eng != B.SEED_FAITHFUL[model]:
                        continue
                    sweep = OURS_QUICK if eng == "ours" else ([(1000, 16, 10)] if eng == "explicit" else QUICK_BASE)
                    if name == "energy":
                        sweep = sweep[:1]
                else:
                    sweep = (ENERGY_SWEEPS if name == "energy" else SWEEPS)[eng]
                for s in sweep:
                    jobs.append((name, model, eng, s))
    return jobs


# --- the error side through the sweep runner ---------------------------------------------------
def _error_job(arg) -> dict:
    job, quick = arg
    return run_one(*job, quick=quick)


def _cost_one(case: str, model: str, engine: str, s, quick: bool) -> tuple[float, float]:
    """(cost, wall) of the same run as run_one, timed alone (no probe)."""
    c = CASES[case]
    sim = build(case, model, engine, s)
    t0 = time.perf_counter()
    run = R.timed_run(sim, c.quick_seconds if quick else c.seconds, None,
                      check_every=1 if isinstance(sim, B.CoreSim) else 10)
    return run.cost, time.perf_counter() - t0


def _work(arg) -> float:
    """A run's rough cost for the order of a parallel sweep: simulated seconds x substeps a second."""
    (case, _model, _engine, (rate, substeps, _it)), quick = arg
    c = CASES[case]
    return (c.quick_seconds if quick else c.seconds) * rate * substeps


def error_rows(jobs: list[tuple], quick: bool, quiet: bool = False, workers: int = 1) -> list[dict]:
    """run_one of every job through the sweep runner, in the jobs' order; on more than one
    worker the errors come from a local pool and each cost is then timed serially here."""
    from ..sweep import run_all

    outs = run_all(_error_job, [(job, quick) for job in jobs], workers=workers, progress=not quiet,
                   desc="accuracy" if workers == 1 else "accuracy errors",
                   longest_first=None if workers == 1 else _work)
    rows = []
    for job, out in zip(jobs, outs):
        if not out.ok:
            raise RuntimeError(f"accuracy run {job}: {out.error}\n{out.trace}")
        rows.append(out.value)
    return rows


def measure(jobs: list[tuple], quick: bool, quiet: bool = False, workers: int = 1) -> list[dict]:
    """Rows of the accuracy sweep: errors on ``workers`` processes, costs always serial."""
    rows = error_rows(jobs, quick, quiet, workers)
    if workers > 1:
        for job, row in R.progress(list(zip(jobs, rows)), "accuracy costs (serial)", quiet=quiet):
            row["cost"], row["wall"] = _cost_one(*job, quick=quick)
    return rows


def run(out_dir, quick: bool = False, quiet: bool = False, cases=None, workers: int = 1) -> dict:
    jobs = plan(quick, cases)
    rows = measure(jobs, quick, quiet, workers)
    # derived metrics become rows of their own cases
    for src, (name, _, models) in DERIVED.items():
        for r in [r for r in rows if r["case"] == src and r["model"] in models]:
            rows.append({**r, "case": name, "error": r.get(name, math.inf), "value": r.get(name, math.nan),
                         "reference": 0.0})
    comparisons = compare(rows)
    R.write_csv(out_dir / "accuracy.csv", rows,
                ["case", "model", "engine", "rate", "substeps", "iterations", "seconds", "cost", "error",
                 "value", "reference", "failed"])
    R.write_csv(out_dir / "accuracy_compare.csv", comparisons)
    plot(out_dir, rows)
    return {"rows": rows, "comparisons": comparisons, "markdown": markdown(rows, comparisons)}


def compare(rows: list[dict]) -> list[dict]:
    out = []
    cases = list(dict.fromkeys(r["case"] for r in rows))
    for case in cases:
        for model in dict.fromkeys(r["model"] for r in rows if r["case"] == case):
            sel = [r for r in rows if r["case"] == case and r["model"] == model]
            ours = [r for r in sel if r["engine"] == "ours"]
            oc, oe = [r["cost"] for r in ours], [r["error"] for r in ours]
            best = min(ours, key=lambda r: (r["error"], r["cost"])) if ours else None
            for eng in dict.fromkeys(r["engine"] for r in sel if r["engine"] != "ours"):
                base = [r for r in sel if r["engine"] == eng]
                bpts = ([r["cost"] for r in base], [r["error"] for r in base])
                cmp = R.compare_fronts((oc, oe), bpts)
                cmp.update(R.budget_ratios((oc, oe), bpts))
                bbest = min(base, key=lambda r: (r["error"], r["cost"]))
                out.append({"case": case, "model": model, "baseline": eng,
                            "seed_faithful": eng == B.SEED_FAITHFUL.get(model),
                            "ours_best_error": best["error"] if best else math.nan,
                            "base_best_error": bbest["error"],
                            "base_stable": sum(1 for r in base if not r["failed"]), "base_runs": len(base),
                            **cmp})
    return out


def plot(out_dir, rows: list[dict]) -> None:
    plt = R.plt()
    markers = {"ours": "o", "explicit": "s", "pymunk-pin": "^", "pymunk-spring": "v", "box2d": "D",
               "box2d-soft": "d", "seed-straight": "P"}
    for case in dict.fromkeys(r["case"] for r in rows):
        models = list(dict.fromkeys(r["model"] for r in rows if r["case"] == case))
        fig, axes = plt.subplots(1, len(models), figsize=(5.2 * len(models), 4.4), squeeze=False)
        for ax, model in zip(axes[0], models):
            sel = [r for r in rows if r["case"] == case and r["model"] == model]
            finite = [r["error"] for r in sel if math.isfinite(r["error"]) and r["error"] > 0]
            top = max(finite) * 10 if finite else 1.0
            for eng in dict.fromkeys(r["engine"] for r in sel):
                er = [r for r in sel if r["engine"] == eng]
                c = np.array([r["cost"] for r in er])
                e = np.array([r["error"] for r in er])
                good = np.isfinite(e) & (e > 0)
                line = ax.scatter(c[good], e[good], marker=markers.get(eng, "x"), label=eng, alpha=0.75,
                                  s=36 if eng == "ours" else 26)
                if np.any(~good):
                    ax.scatter(c[~good], np.full((~good).sum(), top), marker="x", color=line.get_facecolor()[0])
                front = R.pareto(list(c), list(e))
                if front:
                    ax.plot(c[front], e[front], "-", color=line.get_facecolor()[0], lw=1.2)
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("wall s per simulated s (min over 1 s chunks)")
            ax.set_ylabel(CASES[case].metric if case in CASES else DERIVED_METRIC.get(case, "error"))
            ax.set_title(f"{case}: {model} rope")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
        fig.suptitle(f"work-precision, {case} (lines: Pareto fronts; x at top: failed runs)", fontsize=9)
        fig.tight_layout()
        fig.savefig(out_dir / f"accuracy_{case}.png", dpi=110)
        plt.close(fig)


DERIVED_METRIC = {v[0]: v[1] for v in DERIVED.values()}


def markdown(rows: list[dict], comparisons: list[dict]) -> str:
    lines = ["### Accuracy: best error per engine (and its cost)", ""]
    best_rows = []
    for key in dict.fromkeys((r["case"], r["model"], r["engine"]) for r in rows):
        sel = [r for r in rows if (r["case"], r["model"], r["engine"]) == key]
        ok = [r for r in sel if math.isfinite(r["error"])]
        b = min(ok, key=lambda r: r["error"]) if ok else None
        dflt = [r for r in sel if (r["rate"], r["substeps"], r["iterations"]) == DEFAULT_SETTINGS]
        best_rows.append({"case": key[0], "model": key[1], "engine": key[2],
                          "best": b["error"] if b else math.inf,
                          "at": f"{b['rate']} Hz × {b['substeps']} × {b['iterations']}" if b else "—",
                          "cost": b["cost"] if b else math.nan,
                          "default": dflt[0]["error"] if dflt and key[2] == "ours" else "",
                          "stable": f"{len(ok)}/{len(sel)}"})
    lines.append(R.md_table(best_rows, ["case", "model", "engine", "best", "at", "cost", "default", "stable"],
                            ["case", "model", "engine", "best error", "at (rate × substeps × iterations)",
                             "cost (s/s)", "ours at defaults ({}×{}×{})".format(*DEFAULT_SETTINGS), "finite runs"]))
    lines += ["", "### Accuracy: our front vs each baseline's", "",
              "budget ratio = our error / the baseline's best error among its runs that cost no more, "
              "at each point of our front (geometric mean [min, max]; 0 = every such baseline run blew up; "
              "the goal's measure); err ratio = the same from the interpolated fronts over the overlapping "
              "cost range; cost ratio = our cost / baseline cost at equal error. < 1 is in our favour.", ""]
    crow = []
    for c in comparisons:
        crow.append({**c, "budget": _ratio_text(c, "budget_ratio"), "err": _ratio_text(c, "err_ratio"),
                     "costr": _ratio_text(c, "cost_ratio"), "seed": "seed" if c["seed_faithful"] else ""})
    lines.append(R.md_table(crow, ["case", "model", "baseline", "seed", "ours_best_error", "base_best_error",
                                   "budget", "err", "costr", "note"],
                            ["case", "model", "baseline", "", "our best", "baseline best",
                             "budget ratio @ ≤ cost", "err ratio @ cost", "cost ratio @ error", "note"]))
    return "\n".join(lines)


def _ratio_text(c, key) -> str:
    v = c[key]
    if not math.isfinite(v):
        return "—"
    return f"{R.fmt(v)} [{R.fmt(c[key + '_min'])}, {R.fmt(c[key + '_max'])}]"
