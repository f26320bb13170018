"""The chain's state exchange with pymunk: chosen bodies' positions and velocities in one batch call.

The state crosses between pymunk and numpy through pymunk's batch API, one call each way per
substep, so no Python loop runs over the points in the step. A rope's points are added to the
space one after another, so they usually sit in a run of pymunk's body order: the mirror then
copies them with slices, not a gather.
"""
from __future__ import annotations

import numpy as np
import pymunk
import pymunk.batch as pb

_FIELDS = pb.BodyFields.POSITION | pb.BodyFields.VELOCITY
# pymunk.batch's get/set_space_bodies make a request struct and look the iterator up on every call;
# the mirror makes its requests once and runs the same native iteration (pymunk.batch's own calls)
_GET = pb.ffi.addressof(pb.lib, "pmSpaceBodyGetIteratorFuncBatched")
_SET = pb.ffi.addressof(pb.lib, "pmSpaceBodySetIteratorFuncBatched")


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

    The state is kept as complex numbers: each (px, py, vx, vy) row viewed as two complex
    values, so a read or a write is one fancy index each for positions and velocities. A
    leading point that is not a pymunk body (the rope's anchor) is passed in and out alongside.

    Keeps an index of where each chosen body sits in pymunk's native body order;
    the index is rebuilt only when that order changes: the rope added or removed
    points (choose()), or the space's body count changed (a body woke up or was
    added). Nothing falls asleep while a rope exists (World._update_sleep).
    """

    def __init__(self, space: pymunk.Space, buffers: BatchBuffers = SHARED_BUFFERS):
        self.space = space
        self._buffers = buffers
        self._read = buffers.read
        self._ids_all: np.ndarray | None = None
        self._want: np.ndarray = np.zeros(0, dtype=np.int64)
        self._index: np.ndarray = np.zeros(0, dtype=np.intp)  # the anchor row first, then the bodies
        self.data = np.zeros((1, 4))  # all bodies + the anchor row: px, py, vx, vy
        self._cplx = self.data.view(complex)  # the same memory as (position, velocity) pairs
        self._out: pb.Buffer | None = None
        self._get = _request(self._read)
        self._set = None
        self._bodies = np.zeros(0, dtype=np.intp)
        # the rows of the chosen bodies but the last when they are consecutive in pymunk's order, and
        # the last's row (a rope's points are added in a run; the avatar at its end was added before)
        self._span: slice | None = None
        self._last = 0

    def choose(self, bodies: list[pymunk.Body]) -> None:
        self._want = np.array([b.id for b in bodies], dtype=np.int64)
        self._ids_all = None

    def read(self, anchor_z: complex, anchor_v: complex) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities, as complex arrays x + iy: the anchor, then the chosen bodies."""
        if self._ids_all is None:
            self._reindex()
        fresh = self._fetch()
        if fresh.shape[0] != self._ids_all.shape[0]:
            # a body was added or woke up elsewhere in the space: the native order changed
            self._reindex()
            fresh = self._fetch()
        count = fresh.shape[0]
        if count + 1 != self.data.shape[0]:
            self.data, self._out = self._buffers.write(count)
            self._cplx = self.data.view(complex)
            self._index[0] = count
            self._set = _request(self._out)
        self.data[:count] = fresh
        cp = self._cplx
        span = self._span
        if span is not None:  # (slice copies instead of a gather: the rope's bodies are in a run)
            m, last = len(self._index), self._last
            x, v = np.empty(m, dtype=complex), np.empty(m, dtype=complex)
            x[0], v[0] = anchor_z, anchor_v
            x[1:m - 1], v[1:m - 1] = cp[span, 0], cp[span, 1]
            x[m - 1], v[m - 1] = cp[last, 0], cp[last, 1]
            return x, v
        cp[count, 0] = anchor_z
        cp[count, 1] = anchor_v
        idx = self._index
        return cp[idx, 0], cp[idx, 1]

    def _fetch(self) -> np.ndarray:
        """Every body's (px, py, vx, vy) rows, in pymunk's native order (a view of the read buffer)."""
        buf = self._read
        buf._float_arr.num = 0
        buf._int_arr.num = 0
        pb.lib.cpSpaceEachBody(self.space._space, _GET, self._get)
        return np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, 4)

    def _reindex(self) -> None:
        """Find the chosen bodies in pymunk's native order (only after the order changed)."""
        buf = self._read
        buf.clear()
        pb.get_space_bodies(self.space, pb.BodyFields.BODY_ID, buf)
        ids = np.frombuffer(buf.int_buf(), dtype=np.int64).copy()
        buf.clear()
        self._ids_all = ids
        where = {int(i): k for k, i in enumerate(ids)}
        # A chosen body missing here would be asleep: nothing sleeps while a rope exists.
        self._index = np.array([len(ids)] + [where[int(i)] for i in self._want], dtype=np.intp)
        self._bodies = self._index[1:]
        b = self._bodies
        run = b.size > 1 and bool(np.all(np.diff(b[:-1]) == 1))
        self._span = slice(int(b[0]), int(b[-2]) + 1) if run else None
        self._last = int(b[-1]) if b.size else 0

    def write(self, z: np.ndarray, v: np.ndarray) -> None:
        """Write back the bodies' rows of ``z``, ``v`` (as read: the anchor first, not written)."""
        cp, span = self._cplx, self._span
        if span is not None:
            last = self._last
            cp[span, 0] = z[1:-1]
            cp[span, 1] = v[1:-1]
            cp[last, 0] = z[-1]
            cp[last, 1] = v[-1]
        else:
            cp[self._bodies, 0] = z[1:]
            cp[self._bodies, 1] = v[1:]
        arr = self._out._float_arr  # (as pymunk.batch.set_space_bodies: iterate from the first row)
        num = arr.num
        arr.num = 0
        pb.lib.cpSpaceEachBody(self.space._space, _SET, self._set)
        arr.num = num
