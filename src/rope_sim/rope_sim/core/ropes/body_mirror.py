"""The chain's state exchange with pymunk: chosen bodies' positions and velocities in one batch call.

The state crosses between pymunk and numpy through pymunk's batch API, one call each way per
substep, so no Python loop runs over the points in the step; the rows go between pymunk's buffer
and the rope's complex arrays in one kernel call each way (``gather``, ``scatter``), or inside the
chain's substep kernel (substep_kernels.mirrored_substep: ``rows``, then ``push``).
"""
from __future__ import annotations

import numpy as np
import pymunk
import pymunk.batch as pb

from ..jit import kernel

_FIELDS = pb.BodyFields.POSITION | pb.BodyFields.VELOCITY
# pymunk.batch's get/set_space_bodies make a request struct and look the iterator up on every call;
# the mirror makes its requests once and runs the same native iteration (pymunk.batch's own calls)
_GET = pb.ffi.addressof(pb.lib, "pmSpaceBodyGetIteratorFuncBatched")
_SET = pb.ffi.addressof(pb.lib, "pmSpaceBodySetIteratorFuncBatched")
_EACH_BODY = pb.lib.cpSpaceEachBody


def _request(buf: pb.Buffer):
    data = pb.ffi.new("pmBatchedData *")
    data.fields = _FIELDS.value
    data.floatArray = buf._float_arr
    data.intArray = buf._int_arr
    return data


class BatchBuffers:
    """The batch API's buffers, made once and reused, because pymunk 7.4 never frees a Buffer's
    native arrays: one read buffer for every mirror (the sim is single-threaded), one write
    buffer per body count."""

    def __init__(self):
        self.read = pb.Buffer()
        self._write: dict[int, tuple[np.ndarray, pb.Buffer]] = {}

    def write(self, count: int) -> tuple[np.ndarray, pb.Buffer]:
        """A (count + 1, 4) float array whose first ``count`` rows are bound to a pymunk Buffer
        (the extra row holds the rope's anchor, which is not one of pymunk's bodies)."""
        entry = self._write.get(count)
        if entry is None:
            data = np.zeros((count + 1, 4))
            out = pb.Buffer()
            out.set_float_buf(data[:count].ravel())
            entry = self._write[count] = (data, out)
        return entry


SHARED_BUFFERS = BatchBuffers()


class BodyMirror:
    """Reads and writes chosen bodies' positions and velocities in one batch call.

    The state is kept as complex numbers x + iy, positions and velocities. A leading point that
    is not a pymunk body (the rope's anchor) is passed in and out alongside.

    Keeps an index of where each chosen body sits in pymunk's native body order;
    the index is rebuilt only when that order changes: the rope added or removed
    points (choose()), or the space's body count changed (a body woke up or was
    added). Nothing falls asleep while a rope exists (World._update_sleep).
    """

    def __init__(self, space: pymunk.Space, buffers: BatchBuffers = SHARED_BUFFERS):
        self.space = space
        self._buffers = buffers
        self._read = buffers.read
        self._want: np.ndarray = np.zeros(0, dtype=np.int64)
        self._index: np.ndarray = np.zeros(0, dtype=np.intp)  # the anchor row first, then the bodies
        self.data = np.zeros((1, 4))  # all bodies + the anchor row: px, py, vx, vy
        self._out: pb.Buffer | None = None
        self._get = _request(self._read)
        self._set = None
        self._view: tuple | None = None  # (native pointer, count, numpy view) of the read buffer
        self._count_all = -1  # bodies in the space when the index was made (-1: make it)
        self._space_ptr = space._space
        self._read_arr = self._read._float_arr
        self._set_arr = None

    def choose(self, bodies: list[pymunk.Body]) -> None:
        self._want = np.array([b.id for b in bodies], dtype=np.int64)
        self._count_all = -1  # (rows() indexes again)

    def read(self, anchor_z: complex, anchor_v: complex) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities, as complex arrays x + iy: the anchor, then the chosen bodies."""
        fresh = self.rows()
        m = self._index.shape[0]
        x, v = np.empty(m, dtype=np.complex128), np.empty(m, dtype=np.complex128)
        gather(fresh, self.data, self._index, anchor_z, anchor_v, x, v)
        return x, v

    def rows(self) -> np.ndarray:
        """Every body's (px, py, vx, vy) rows in pymunk's native order, with the index and the write
        buffer made current for them: ``gather``'s input (``read``, or a kernel that gathers itself)."""
        fresh = self._fetch()
        if fresh.shape[0] != self._count_all:
            # the rope chose its bodies again, or a body was added or woke up elsewhere in the
            # space: the native order changed
            self._reindex()
            fresh = self._fetch()
        count = fresh.shape[0]
        if count + 1 != self.data.shape[0]:
            self.data, self._out = self._buffers.write(count)
            self._index[0] = count
            self._set = _request(self._out)
            self._set_arr = self._out._float_arr
        return fresh

    @property
    def index(self) -> np.ndarray:
        """Where each point's row is: the anchor's (the write buffer's extra row) first, then the chosen bodies'."""
        return self._index

    def _fetch(self) -> np.ndarray:
        """Every body's (px, py, vx, vy) rows, in pymunk's native order (a view of the read buffer)."""
        fa = self._read_arr
        fa.num = 0
        self._read._int_arr.num = 0
        _EACH_BODY(self._space_ptr, _GET, self._get)
        # the same native array with the same count as last time: the same view (making one costs
        # more than the read)
        ptr, num = fa.arr, fa.num
        view = self._view
        if view is None or view[1] != num or view[0] != ptr:
            view = self._view = (ptr, num, np.frombuffer(self._read.float_buf(), dtype=np.float64).reshape(-1, 4))
        return view[2]

    def _reindex(self) -> None:
        """Find the chosen bodies in pymunk's native order (only after the order changed)."""
        buf = self._read
        buf.clear()
        pb.get_space_bodies(self.space, pb.BodyFields.BODY_ID, buf)
        ids = np.frombuffer(buf.int_buf(), dtype=np.int64).copy()
        buf.clear()
        self._count_all = len(ids)
        where = {int(i): k for k, i in enumerate(ids)}
        # A chosen body missing here would be asleep: nothing sleeps while a rope exists.
        self._index = np.array([len(ids)] + [where[int(i)] for i in self._want], dtype=np.intp)

    def write(self, z: np.ndarray, v: np.ndarray) -> None:
        """Write back the bodies' rows of ``z``, ``v`` (as read: the anchor first, not written)."""
        scatter(self.data, self._index, z, v)
        self.push()

    def push(self) -> None:
        """Hand the write buffer ``data`` to pymunk (``write``, or after a kernel scattered into it)."""
        arr = self._set_arr  # (as pymunk.batch.set_space_bodies: iterate from the first row)
        num = arr.num
        arr.num = 0
        _EACH_BODY(self._space_ptr, _SET, self._set)
        arr.num = num


def space_gravity(space: pymunk.Space) -> tuple[float, float]:
    """The space's gravity, through Chipmunk's accessor (``Space.gravity`` builds a Vec2d each read)."""
    g = pb.lib.cpSpaceGetGravity(space._space)
    return g.x, g.y


@kernel
def gather(fresh, data, index, anchor_z, anchor_v, x, v):
    """Copy every body's (px, py, vx, vy) row ``fresh`` into the write buffer ``data`` (so the
    bodies the rope does not move are written back as they were) and the positions and velocities
    of rows ``index[1:]`` into the complex ``x[1:]``, ``v[1:]``, after the anchor's (filled in place:
    a returned array costs numba more to hand back than the copy)."""
    for i in range(fresh.shape[0]):
        for j in range(4):
            data[i, j] = fresh[i, j]
    x[0], v[0] = anchor_z, anchor_v
    for k in range(1, index.shape[0]):
        r = index[k]
        x[k] = complex(data[r, 0], data[r, 1])
        v[k] = complex(data[r, 2], data[r, 3])


@kernel
def scatter(data, index, z, v):
    """Write complex positions and velocities ``z[1:]``, ``v[1:]`` into rows ``index[1:]``."""
    for k in range(1, index.shape[0]):
        r = index[k]
        data[r, 0], data[r, 1] = z[k].real, z[k].imag
        data[r, 2], data[r, 3] = v[k].real, v[k].imag
