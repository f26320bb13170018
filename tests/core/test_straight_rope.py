"""The straight (wrapping) rope and the corner index.

Scene: a 20 x 15 m room (0.5 m tiles) with a ceiling to anchor on at y = 14.5 and one isolated
0.5 m peg [11.5, 12] x [11.5, 12], below and to the right of the anchor (10, 14.5). A 6 m rope,
5 kg avatar, 60 Hz, EA = 1e8 N (the inextensible setting).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from rope_sim.core.corners import CornerIndex
from rope_sim.core.level import Level
from rope_sim.core.world import World, WorldOptions

TS = 0.5
ANCHOR = (10.0, 14.5)
L = 6.0
PEG = (11.5, 11.5, 12.0, 12.0)
PEG_CORNER = (11.5, 11.5)  # the bottom-left corner: the first one a swing to the right meets
BASE = {"physics.rate": 60, "avatar.mass": 5.0, "rope.type": "straight", "rope.stiffness": 1e8,
        "rope.max_length": 12.0}


def make_grid(far_pegs: bool = False) -> np.ndarray:
    g = np.zeros((30, 40), dtype=bool)
    g[-1, :] = True  # ceiling, y 14.5 .. 15
    g[23, 23] = True  # the peg
    if far_pegs:  # a field of pegs the rope never comes near (x >= 16.5, y <= 6)
        for r in range(1, 12, 2):
            for c in range(33, 40, 2):
                g[r, c] = True
    return g


def release_world(angle_deg: float = 50.0, params=None, far_pegs=False, options=None) -> World:
    a = math.radians(angle_deg)
    spawn = (ANCHOR[0] - L * math.sin(a), ANCHOR[1] - L * math.cos(a))
    level = Level.from_grid(make_grid(far_pegs), TS, spawn)
    world = World(level, {**BASE, **(params or {})}, options=options)
    res = world.attach(ANCHOR)
    assert res.ok, res.reason
    return world


# --- an independent segment-vs-rectangle test (Liang-Barsky clipping) ------------------------
def segment_enters_box(p, q, box, tol=1e-6) -> bool:
    """True when the segment p-q passes through the open box shrunk by tol."""
    x0, y0, x1, y1 = box[0] + tol, box[1] + tol, box[2] - tol, box[3] - tol
    t0, t1 = 0.0, 1.0
    dx, dy = q[0] - p[0], q[1] - p[1]
    for den, num in ((-dx, p[0] - x0), (dx, x1 - p[0]), (-dy, p[1] - y0), (dy, y1 - p[1])):
        if den == 0.0:
            if num < 0.0:
                return False
            continue
        t = num / den
        if den < 0.0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
        if t0 > t1:
            return False
    return t0 < t1


def test_segment_checker_itself():
    box = (0.0, 0.0, 1.0, 1.0)
    assert segment_enters_box((-1, 0.5), (2, 0.5), box)
    assert segment_enters_box((0.5, 0.5), (0.6, 0.6), box)
    assert not segment_enters_box((-1, 0.0), (2, 0.0), box)  # along a face
    assert not segment_enters_box((-1, 1.0), (1.0, 3.0), box)  # through a corner only
    assert not segment_enters_box((-1, -1), (-0.5, 2), box)
    assert segment_enters_box((-0.5, 0.6), (0.6, -0.5), box)  # cuts the corner


def clear_of_blocks(points, blocks) -> list:
    bad = []
    for i in range(len(points) - 1):
        for b in blocks:
            if segment_enters_box(points[i], points[i + 1], (b.x0, b.y0, b.x1, b.y1)):
                bad.append((i, b))
    return bad


def run(world, frames, until=None):
    """Step, collecting wrap events, the worst length error and any segment inside a block."""
    events, worst, crossings = [], 0.0, []
    rest0 = world.rope.rest_length
    for f in range(frames):
        world.step()
        events += [e for e in world.pop_events() if e["kind"] in ("wrap", "unwrap")]
        r = world.rope
        worst = max(worst, abs(r.length - rest0) / rest0)
        crossings += clear_of_blocks(r.points(), world.level.blocks)
        if until is not None and until(world, events):
            break
    return events, worst, crossings


def back_on_the_left(world, events):
    """The avatar has swung round the peg, back, and reached its left turning point."""
    v = world.avatar.body.velocity
    return any(e["kind"] == "unwrap" for e in events) and world.avatar.body.position.x < ANCHOR[0] and v.x > 0


# --- the pendulum round the peg ----------------------------------------------------------------
def test_swing_round_peg_and_back_wraps_once_unwraps_once():
    world = release_world(50.0)
    events, worst, crossings = run(world, 600, until=back_on_the_left)
    assert back_on_the_left(world, events), "the swing did not come back"
    kinds = [e["kind"] for e in events]
    assert kinds == ["wrap", "unwrap"], kinds
    # The pivot sits just outside the peg's bottom-left corner, off the solid.
    for e in events:
        px, py = e["point"]
        assert math.hypot(px - PEG_CORNER[0], py - PEG_CORNER[1]) < 2e-3
        assert px < PEG_CORNER[0] and py < PEG_CORNER[1]
    assert worst < 0.005, f"length error {worst:.2%}"
    assert not crossings, crossings[:3]
    assert world.rope.pivots == []


def test_wrap_changes_the_swing_radius():
    """After the wrap the avatar swings on the shorter radius round the pivot."""
    world = release_world(50.0)
    run(world, 600, until=lambda w, ev: len(ev) >= 1)
    for _ in range(20):
        world.step()
    r = world.rope
    assert len(r.pivots) == 1
    pivot = r.pivots[0].anchor.world()
    a = np.array(world.avatar.body.position)
    fixed = math.hypot(*(pivot - np.array(ANCHOR)))
    assert abs(np.hypot(*(a - pivot)) - (L - fixed)) < 0.01 * L
    assert abs(r.last_rest - (L - fixed)) < 1e-9
    assert r.points().shape == (3, 2)


@pytest.mark.parametrize("substeps", [4, 1])
def test_fast_swing_does_not_miss_corners(substeps):
    # Hanging straight down, kicked to 30 m/s: the rope winds round the peg several times.
    world = release_world(0.0, {"physics.substeps": substeps})
    world.avatar.body.velocity = (30.0, 0.0)
    events, worst, crossings = run(world, 40)
    wraps = [e for e in events if e["kind"] == "wrap"]
    assert wraps, "no wrap at 30 m/s"
    first = wraps[0]["point"]
    assert math.hypot(first[0] - PEG_CORNER[0], first[1] - PEG_CORNER[1]) < 2e-3
    assert len(wraps) >= 3  # wound past at least three of the peg's corners
    assert not crossings, crossings[:3]
    assert worst < 0.005, f"length error {worst:.2%}"


def wraps_undone(events) -> bool:
    """Every wrap in ``events`` is unwound again, innermost first (a stack of points)."""
    stack = []
    for e in events:
        if e["kind"] == "wrap":
            stack.append(e["point"])
        elif e["kind"] == "unwrap":
            if not stack or stack.pop() != e["point"]:
                return False
        else:
            return False
    return not stack


def test_reel_in_and_out_keeps_the_pivots():
    speed = 2.0
    world = release_world(50.0, {"rope.reel_speed": speed})
    run(world, 600, until=lambda w, ev: len(ev) >= 1)
    r = world.rope
    pivots = [p.anchor.world().tolist() for p in r.pivots]
    assert len(pivots) == 1
    fixed = r.rest_length - r.last_rest
    rest0 = r.rest_length
    world.set_input(0.0, -1.0)  # down: shorten (the world's winch ramps up to the reel speed)
    events, worst, crossings = run(world, 20)
    shortened = rest0 - r.rest_length
    assert 0.5 * speed * 20 * world.dt < shortened <= speed * 20 * world.dt + 1e-9
    assert [p.anchor.world().tolist() for p in r.pivots] == pivots and not events
    assert r.rest_length - r.last_rest == pytest.approx(fixed, abs=1e-9)  # only the last segment changed
    assert abs(r.length - r.rest_length) < 0.005 * rest0  # taut: it follows the winch
    assert not crossings
    rest1 = r.rest_length
    world.set_input(0.0, 1.0)  # up: lengthen
    events, worst, crossings = run(world, 40)
    assert r.rest_length > rest1 + 0.5
    # the longer rope may touch the peg's next corner on the swing and come off it again (it
    # does since the swing keeps its energy); the pivot it had stays where it was throughout
    assert [p.anchor.world().tolist() for p in r.pivots] == pivots and wraps_undone(events)
    assert r.rest_length - r.last_rest == pytest.approx(fixed, abs=1e-9)
    assert r.length <= r.rest_length * 1.005
    assert not crossings
    world.set_input(0.0, 0.0)


def test_reel_in_clamps_the_last_segment_at_a_centimetre():
    world = release_world(50.0)
    run(world, 600, until=lambda w, ev: len(ev) >= 1)
    r = world.rope
    r.set_rest_length(0.1)  # far shorter than the fixed part (3.35 m)
    assert r.last_rest == pytest.approx(0.01)
    assert r.rest_length == pytest.approx(math.hypot(*(r.pivots[0].anchor.world() - np.array(ANCHOR))) + 0.01)


def test_release_leaves_the_space_as_it_was():
    world = release_world(50.0)
    base = world.baseline_counts
    assert world.rope.body_count == 0 and world.rope.constraint_count == 1
    run(world, 600, until=lambda w, ev: len(ev) >= 1)
    assert world.counts() == base
    assert world.release()
    assert world.counts() == base
    assert world.rope is None


def test_stiffness_change_is_live():
    """Static stretch of a hanging rope follows T·L/EA, before and after a live change."""
    world = release_world(0.0, {"rope.stiffness": 2000.0, "rope.damping": 400.0})
    m, g = 5.0, 9.81

    def settled_stretch():
        world.step(300)
        r = world.rope
        assert r.tension == pytest.approx(m * g, rel=0.01)
        return r.length - r.rest_length, r.tension

    s1, t1 = settled_stretch()
    assert s1 == pytest.approx(t1 * L / 2000.0, rel=0.03)
    world.set_params({"rope.stiffness": 8000.0})
    s2, t2 = settled_stretch()
    assert s2 == pytest.approx(t2 * L / 8000.0, rel=0.03)
    assert s2 == pytest.approx(s1 / 4, rel=0.05)
    e = world.rope.energy(g)
    assert e == pytest.approx(0.5 * 8000.0 / L * s2 * s2, rel=0.01)


def test_inextensible_setting_barely_stretches():
    world = release_world(0.0)
    world.step(120)
    r = world.rope
    assert abs(r.length - r.rest_length) < 1e-4  # T·L/EA = 49 N · 6 m / 1e8 N = 3 µm


# --- the corner index ------------------------------------------------------------------------
def test_corner_index_returns_exactly_the_corners_in_a_box():
    rng = np.random.default_rng(7)
    grid = rng.random((40, 60)) < 0.2
    grid[0, 0] = False  # the spawn's tile
    level = Level.from_grid(grid, 0.32, (0.16, 0.16))
    corners = level.corners()
    extra = rng.uniform(-3.0, 25.0, size=(200, 2))  # off-grid points too
    pts = np.vstack([corners, extra])
    index = CornerIndex(pts, level.tile_size)
    boxes = []
    for _ in range(300):
        x = np.sort(rng.uniform(-4.0, 26.0, 2))
        y = np.sort(rng.uniform(-4.0, 16.0, 2))
        boxes.append((x[0], y[0], x[1], y[1]))
    # Boxes whose edges lie exactly on corner coordinates (closed boundary counts).
    for k in range(0, len(corners), 37):
        cx, cy = corners[k]
        boxes.append((cx, cy, cx + 0.64, cy + 0.64))
        boxes.append((cx - 0.96, cy - 0.32, cx, cy))
        boxes.append((cx, cy, cx, cy))
    boxes.append((-100.0, -100.0, 100.0, 100.0))  # huge: the vectorised path
    boxes.append((5.0, 5.0, 4.0, 6.0))  # inverted: empty
    for x0, y0, x1, y1 in boxes:
        got = np.sort(index.query(x0, y0, x1, y1))
        want = np.flatnonzero((pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1))
        assert np.array_equal(got, want), (x0, y0, x1, y1)
    assert index.queries == len(boxes)
    scan = CornerIndex(pts, level.tile_size, scan=True)
    assert len(scan.query(0.0, 0.0, 0.1, 0.1)) == len(pts)


def test_corner_index_empty_and_bad_cell():
    index = CornerIndex(np.zeros((0, 2)), 0.5)
    assert len(index.query(0, 0, 10, 10)) == 0
    with pytest.raises(ValueError):
        CornerIndex(np.zeros((3, 2)), 0.0)


def _logged_candidates(world):
    """Wrap the world's corner index so that every index handed out is recorded."""
    index = world.corners
    seen = []
    inner = index.query

    def query(x0, y0, x1, y1):
        idx = inner(x0, y0, x1, y1)
        seen.append(((x0, y0, x1, y1), np.array(idx)))
        return idx

    index.query = query
    return index, seen


def test_wrap_code_never_looks_at_far_corners():
    world = release_world(50.0, far_pegs=True)
    index, seen = _logged_candidates(world)
    far = np.flatnonzero(index.points[:, 0] >= 16.5)
    assert len(far) >= 80
    events, _, crossings = run(world, 600, until=back_on_the_left)
    assert [e["kind"] for e in events] == ["wrap", "unwrap"]
    assert not crossings
    assert seen, "the wrap code never queried the index"
    handed = np.concatenate([idx for _, idx in seen])
    assert not np.isin(far, handed).any()
    # Every corner examined lies in the box of the swept triangle it was asked for.
    for (x0, y0, x1, y1), idx in seen:
        p = index.points[idx]
        assert np.all((p[:, 0] >= x0) & (p[:, 0] <= x1) & (p[:, 1] >= y0) & (p[:, 1] <= y1))
    assert len(handed) < 0.05 * len(seen) * len(index.points)


def test_scan_mode_examines_everything_and_wraps_the_same():
    world = release_world(50.0, far_pegs=True, options=WorldOptions(corner_query="scan"))
    index, seen = _logged_candidates(world)
    assert index.scan
    events, _, crossings = run(world, 600, until=back_on_the_left)
    assert [e["kind"] for e in events] == ["wrap", "unwrap"]
    assert not crossings
    handed = np.concatenate([idx for _, idx in seen])
    far = np.flatnonzero(index.points[:, 0] >= 16.5)
    assert np.isin(far, handed).all()  # the scan looks at the far corners: the check above can fail


def test_initial_line_through_a_block_is_rejected():
    # Released from the right past the peg's line: the straight start line would cut the peg.
    a = math.radians(-30.0)
    spawn = (ANCHOR[0] - L * math.sin(a), ANCHOR[1] - L * math.cos(a))
    world = World(Level.from_grid(make_grid(False), TS, spawn), BASE)
    res = world.attach(ANCHOR)
    assert not res.ok and "passes through a block" in res.reason
    assert world.rope is None
    assert release_world(50.0).rope is not None


# --- an avatar on the ground against the rope's pull -----------------------------------------

def _post_world(kind_params=None):
    """open_box with a post of blocks at x 26..26.5, y 0.5..2: the avatar stands on the floor
    at x = 20 and the rope runs level to the post's face."""
    from rope_sim import scenes

    post = [(52, r) for r in range(1, 4)]
    world = World(scenes.open_box(post), {**BASE, "rope.reel_speed": 2.0, **(kind_params or {})}, (20.0, 0.8))
    world.step(30)  # settle on the floor
    assert world.avatar.on_ground
    y = world.avatar.body.position.y
    assert world.attach((26.0, y)).ok
    return world


def test_the_feet_cannot_hold_against_a_fixed_end():
    # Reeling in towards a fixed post along the floor: no footing can shorten a rope whose
    # other end does not move, so the avatar is dragged the reeled length towards the post.
    world = _post_world()
    x0 = world.avatar.body.position.x
    rest0 = world.rope.rest_length
    world.set_input(0, -1)
    world.step(60)
    reeled = rest0 - world.rope.rest_length
    assert reeled > 1.0
    assert world.avatar.body.position.x - x0 == pytest.approx(reeled, abs=0.05)
    assert world.rope.length == pytest.approx(world.rope.rest_length, abs=1e-3)



def _trajectory(fast: bool, make, inputs) -> np.ndarray:
    from rope_sim.core.ropes.base import RopeOptions

    world = make()
    # (projected every substep: the integrated ones run one kernel on either path)
    world.rope.ctx.options = RopeOptions(pinned_fast_path=fast, free_flight=False)
    out = []
    for f in range(len(inputs)):
        world.set_input(*inputs[f])
        world.step()
        b = world.avatar.body
        out.append((b.position.x, b.position.y, b.velocity.x, b.velocity.y, world.rope.tension, world.rope.passes))
    return np.array(out)


def _kicked_world():
    world = release_world(0.0, {"physics.substeps": 4, "rope.damping": 50.0}, far_pegs=True)
    world.avatar.body.velocity = (30.0, 0.0)
    return world


def _state_trace(common: bool, make, inputs) -> list:
    """Everything a frame leaves behind, as exact values (repr), with the usual substep as one
    kernel (straight_kernels.py) or as the Python steps."""
    from rope_sim.core.ropes.base import RopeOptions

    world = make()
    world.rope.ctx.options = RopeOptions(common_kernel=common)
    out = []
    for move in inputs:
        world.set_input(*move)
        world.step()
        b, r = world.avatar.body, world.rope
        out.append(repr((tuple(b.position), tuple(b.velocity), r.tension, r.passes, r.rest_length, r.wraps,
                         r.unwraps, r.sweeps, r.candidates, r.points().tolist(), world.pop_events())))
    return out


@pytest.mark.parametrize("scene", ["peg swing, damped", "kicked round the peg", "standing, reeled in and out"])
def test_the_common_substep_kernel_matches_the_python_steps_exactly(scene):
    # The kernel decides a substep only where the Python steps would wrap and unwrap nothing,
    # and then in the same arithmetic: every frame, counters and events included, is the same.
    if scene == "peg swing, damped":
        make = lambda: release_world(50.0, params={"rope.damping": 5.0})  # noqa: E731
        inputs = [(0.0, 0.0)] * 400
    elif scene == "kicked round the peg":
        make, inputs = _kicked_world, [(0.0, 0.0)] * 120
    else:
        make = _standing_world
        inputs = [(1.0, 0.0)] * 30 + [(0.0, -1.0)] * 120 + [(0.0, 0.0)] * 60 + [(0.0, 1.0)] * 60 + [(-1.0, 0.0)] * 60
    calls = {True: 0, False: 0}
    from rope_sim.core.ropes import straight

    inner = straight.StraightRope._common_substep

    def counted(self, *args):
        done = inner(self, *args)
        calls[done is not None] += 1
        return done

    straight.StraightRope._common_substep = counted
    try:
        kernel = _state_trace(True, make, inputs)
        assert calls[True] > calls[False] > 0  # most substeps by the kernel, some handed back
        python = _state_trace(False, make, inputs)
    finally:
        straight.StraightRope._common_substep = inner
    assert kernel == python
    assert "'wrap'" in "".join(kernel) or scene.startswith("standing")


def _standing_world():
    from rope_sim import scenes

    world = World(scenes.open_box(), {"rope.type": "straight", "rope.damping": 20.0}, (20.0, 1.0))
    for _ in range(30):  # land
        world.step()
    assert world.attach((23.0, 25.0)).ok
    return world


@pytest.mark.parametrize("scene", ["peg swing", "standing, reeled in and out"])
def test_plain_python_projection_matches_the_numpy_one(scene):
    # The projection from a static point runs in plain Python (numpy's call overhead was most of
    # the straight rope's cost); it must be the same solve: slack, taut, SHAKE, closest point
    # after a wrap, footing and damping.
    if scene == "peg swing":
        make = lambda: release_world(50.0, params={"rope.damping": 5.0})  # noqa: E731
        inputs = [(0.0, 0.0)] * 400
    else:
        make = _standing_world
        inputs = [(1.0, 0.0)] * 30 + [(0.0, -1.0)] * 120 + [(0.0, 0.0)] * 60 + [(0.0, 1.0)] * 60 + [(-1.0, 0.0)] * 60
    fast, numpy_path = _trajectory(True, make, inputs), _trajectory(False, make, inputs)
    assert np.abs(fast[:, :4] - numpy_path[:, :4]).max() < 1e-9
    assert np.abs(fast[:, 4] - numpy_path[:, 4]).max() < 1e-6 * max(1.0, np.abs(numpy_path[:, 4]).max())
    assert (fast[:, 5] == numpy_path[:, 5]).all()
    assert np.ptp(fast[:, 1]) > 0.5 and fast[:, 4].max() > 10.0  # it moved, on a taut rope


def test_push_out_skips_pymunk_only_where_no_block_can_touch_the_avatar():
    # The push-out asks pymunk only when the avatar's box may overlap a static block: wherever it
    # says no, pymunk's own query finds no static solid within the collision slop.
    world = release_world(50.0, far_pegs=True)
    rope, body, shape = world.rope, world.avatar.body, world.avatar.shape
    rng = np.random.default_rng(3)
    said = {True: 0, False: 0}
    for k in range(3000):  # short random walks from random places: the cached boxes are reused and renewed
        if k % 20 == 0:
            x, y = rng.uniform(0.0, world.level.width), rng.uniform(0.0, world.level.height)
        x, y = float(x + rng.normal(0.0, 0.03)), float(y + rng.normal(0.0, 0.03))
        near = rope._blocks.near(x, y)
        said[near] += 1
        if not near:
            body.position = (x, y)
            hits = [i for i in world.space.shape_query(shape)
                    if i.shape.body.body_type == body.STATIC and i.contact_point_set.points
                    and max(-p.distance for p in i.contact_point_set.points) > 0.0]
            assert not hits, (x, y)
    assert said[True] > 100 and said[False] > 100, said


def test_the_common_kernel_takes_parameter_changes_at_once():
    # The usual substep's kernel keeps its fixed arguments (stiffness, damping, iterations)
    # between substeps: a live change must reach it on the next substep, as it reaches the
    # Python steps, frame for frame.
    from rope_sim.core.ropes.base import RopeOptions

    def run(common: bool, change: bool) -> list:
        world = release_world(50.0, params={"rope.damping": 5.0})
        world.rope.ctx.options = RopeOptions(common_kernel=common)
        out = []
        for k in range(200):
            if change and k == 100:
                world.set_params({"rope.damping": 40.0, "rope.stiffness": 5000.0, "physics.iterations": 3})
            world.step()
            b, r = world.avatar.body, world.rope
            out.append(repr((tuple(b.position), tuple(b.velocity), r.tension, r.passes)))
        return out

    changed = run(True, True)
    assert changed == run(False, True)
    assert changed[:100] == run(True, False)[:100] and changed[100:] != run(True, False)[100:]
