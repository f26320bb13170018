"""Mechanical energy from positions alone, the same way for every engine (issue 14, item 7b).

An engine's own energy mixes positions and velocities its integrator holds at different times
(pymunk's velocity is half a substep away from its positions), which would count as error. So
the benchmarks sample positions only: ``EnergySampler`` asks the runner (``report.timed_run``)
to step a sampled frame and the next one substep by substep, and computes the energy at the
frame's end from the points one substep before, at and one substep after it
(``position_energy``). A Sim taking part has ``points()`` (complex, anchor first),
``energy_model()`` -> (masses of points 1.., rest lengths, EA or inf) and ``step(hook)``.
"""
from __future__ import annotations

import math

import numpy as np

G = 9.81


def position_energy(prev, cur, nxt, h1: float, h2: float, masses, rest, stiffness: float,
                    gravity: float = G) -> float:
    """Mechanical energy at the time of ``cur`` from positions alone (points as complex, anchor first).

    ``prev`` and ``nxt`` are the points h1 before and h2 after; velocities are their second-order
    central difference (the three-point formula, exact for a parabola also when h1 ≠ h2).
    ``masses`` weigh points 1.. (0 for a fixed point); the elastic energy ½·EA/l·(|Δx| − l)² of
    each segment of finite ``stiffness`` (rest l; NaN rests are fixed segments, e.g. wrapped
    ones), none for an inextensible model (inf). Potential energy from y = 0.
    """
    prev, cur, nxt = (np.asarray(a, dtype=complex) for a in (prev, cur, nxt))
    v = (h1 * h1 * (nxt - cur) + h2 * h2 * (cur - prev)) / (h1 * h2 * (h1 + h2))
    m = np.asarray(masses, dtype=float)
    e = float(np.sum(0.5 * m * np.abs(v[1:]) ** 2 + m * gravity * cur[1:].imag))
    return e + _elastic(cur, rest, stiffness)


def _elastic(points, rest, stiffness: float) -> float:
    if not math.isfinite(stiffness):
        return 0.0
    rest = np.asarray(rest, dtype=float)
    live = np.isfinite(rest)
    s = np.abs(np.diff(points))[live] - rest[live]
    return 0.5 * float(np.sum(stiffness / rest[live] * s * s))



class EnergySampler:
    """Energy at every ``every``-th frame's end (``energy``), and E(0) of the release at rest (``e0``).

    Frame f ≡ 0 (mod every) keeps its last two substeps' points (t_f − h1 and t_f), frame f + 1
    its first (t_f + h2); the energy at t_f is computed from the three. Those two frames are
    stepped through the hook and so left out of the runner's timing.
    """

    def __init__(self, sim, every: int = 6, gravity: float = G):
        self.sim, self.every, self.g = sim, max(int(every), 2), gravity  # (a sample spans two frames)
        self.energy: list[float] = []
        self._sub: list = []
        self._held = None
        masses, rest, ea = sim.energy_model()
        z = sim.points()
        self.e0 = float(np.sum(np.asarray(masses) * gravity * z[1:].imag)) + _elastic(z, rest, ea)

    def substep_hook(self, f: int):
        """The runner's per-frame question: a hook to capture this frame's substeps, or None."""
        if f % self.every not in (0, 1):
            return None
        cap = self._sub
        cap.clear()
        sim = self.sim
        start = f % self.every == 0

        def hook(k, h):
            if start:
                cap.append((h, sim.points()))
                if len(cap) > 2:
                    del cap[0]
            elif k <= 1:
                cap.append((h, sim.points()))

        hook.after = self._hold if start else self._finish
        return hook

    def _hold(self) -> None:
        (_, prev), (h1, cur) = self._sub
        self._held = (prev, cur, h1)

    def _finish(self) -> None:
        if self._held is None or len(self._sub) < 2:
            return
        prev, cur, h1 = self._held
        h2, nxt = self._sub[1]
        if len(prev) == len(cur) == len(nxt):  # (a wrap between the samples changes the points)
            masses, rest, ea = self.sim.energy_model()
            self.energy.append(position_energy(prev, cur, nxt, h1, h2, masses, rest, ea, self.g))
        self._held = None
