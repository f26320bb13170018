"""The chain's in-place exchange with pymunk's bodies (core/ropes/body_mirror.py)."""
from __future__ import annotations

import numpy as np
import pymunk
import pytest

from rope_sim.core.ropes import body_mirror
from rope_sim.core.ropes.body_mirror import BodyMirror


def _space_with_bodies(count: int) -> tuple[pymunk.Space, list[pymunk.Body]]:
    space = pymunk.Space()
    space.gravity = (0.0, -9.81)
    bodies = []
    for i in range(count):
        b = pymunk.Body(0.1 + i, float("inf") if i % 2 else 0.7)
        b.position, b.velocity, b.angle = (0.5 * i, -1.0 - i), (2.0 - i, 0.25 * i), 0.3 * i
        space.add(b, pymunk.Circle(b, 0.1))
        bodies.append(b)
    space.add(pymunk.Body(body_type=pymunk.Body.KINEMATIC))  # a body the mirror does not take
    return space, bodies


def test_the_mirror_reads_what_pymunk_reads_and_pymunk_sees_what_it_writes():
    space, bodies = _space_with_bodies(5)
    space.step(0.01)  # (rotating bodies too: the transform is pymunk's own)
    chosen = [bodies[3], bodies[0], bodies[4], bodies[1]]  # (any order, not pymunk's)
    mirror = BodyMirror()
    mirror.choose(chosen)
    x, v = mirror.read(1 + 2j, 3 - 4j)
    assert (x[0], v[0]) == (1 + 2j, 3 - 4j)  # the anchor's, passed through
    assert x[1:].tolist() == [complex(*b.position) for b in chosen]
    assert v[1:].tolist() == [complex(*b.velocity) for b in chosen]
    z = np.array([0j, 1.5 + 2.5j, -3.0 + 0.125j, 7.0 - 1.0j, 0.5 + 0.5j])
    u = np.array([0j, -1.0 + 1.0j, 2.0 + 0.0j, 0.0 - 3.5j, 0.25 + 0.75j])
    untouched = (tuple(bodies[2].position), tuple(bodies[2].velocity))
    mirror.write(z, u)
    assert [complex(*b.position) for b in chosen] == z[1:].tolist()
    assert [complex(*b.velocity) for b in chosen] == u[1:].tolist()
    assert (tuple(bodies[2].position), tuple(bodies[2].velocity)) == untouched
    # and pymunk steps on from what was written, as after its own setters
    twin_space, twins = _space_with_bodies(5)
    twin_space.step(0.01)
    for b, zk, uk in zip([twins[3], twins[0], twins[4], twins[1]], z[1:], u[1:]):
        b.position, b.velocity = (zk.real, zk.imag), (uk.real, uk.imag)
    space.step(0.01)
    twin_space.step(0.01)
    assert [tuple(b.position) for b in bodies] == [tuple(b.position) for b in twins]
    assert [tuple(b.velocity) for b in bodies] == [tuple(b.velocity) for b in twins]


def test_a_pymunk_whose_bodies_are_laid_out_otherwise_is_refused(monkeypatch):
    body_mirror.check_layout()  # (this pymunk's layout passes)
    monkeypatch.setattr(body_mirror, "V_X", body_mirror.V_X + 2)
    with pytest.raises(ImportError, match="pymunk .*cpBody"):
        body_mirror.check_layout()


def test_a_body_whose_centre_of_gravity_is_not_its_origin_is_refused():
    b = pymunk.Body(1.0, 1.0)
    b.center_of_gravity = (0.1, 0.0)
    with pytest.raises(ValueError, match="centre of gravity"):
        BodyMirror().choose([pymunk.Body(1.0, 1.0), b])


def test_bodies_made_in_another_thread_are_read_and_written_too():
    # (another thread's bodies come from another malloc arena, terabytes away: the view spans it)
    import threading

    here = pymunk.Body(1.0, float("inf"))
    there: list[pymunk.Body] = []
    maker = threading.Thread(target=lambda: there.extend(pymunk.Body(1.0, float("inf")) for _ in range(3)))
    maker.start()
    maker.join()
    chosen = there + [here]
    for i, b in enumerate(chosen):
        b.position, b.velocity = (i + 0.5, -i), (2.0 * i, 0.25)
    mirror = BodyMirror()
    mirror.choose(chosen)
    x, v = mirror.read(0j, 0j)
    assert x[1:].tolist() == [complex(*b.position) for b in chosen]
    assert v[1:].tolist() == [complex(*b.velocity) for b in chosen]
    z = np.array([0j, 1 + 1j, 2 + 2j, 3 + 3j, 4 - 4j])
    mirror.write(z, -z)
    assert [complex(*b.position) for b in chosen] == z[1:].tolist()
    assert [complex(*b.velocity) for b in chosen] == (-z[1:]).tolist()
