"""The chain's state exchange with pymunk: chosen bodies' positions and velocities in one batch call.

The state crosses between pymunk and numpy through pymunk's batch API, one call each way per
substep, so no Python loop runs over the points in the step.
"""
from __future__ import annotations

import numpy as np
import pymunk
import pymunk.batch as pb

_FIELDS = pb.BodyFields.POSITION | pb.BodyFields.VELOCITY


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

    def choose(self, bodies: list[pymunk.Body]) -> None:
        self._want = np.array([b.id for b in bodies], dtype=np.int64)
        self._ids_all = None

    def read(self, anchor_z: complex, anchor_v: complex) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities, as complex arrays x + iy: the anchor, then the chosen bodies."""
        buf = self._read
        buf.clear()
        if self._ids_all is None:
            self._reindex()
        pb.get_space_bodies(self.space, _FIELDS, buf)
        fresh = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, 4)
        if fresh.shape[0] != self._ids_all.shape[0]:
            # a body was added or woke up elsewhere in the space: the native order changed
            self._reindex()
            buf.clear()
            pb.get_space_bodies(self.space, _FIELDS, buf)
            fresh = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, 4)
        count = fresh.shape[0]
        if count + 1 != self.data.shape[0]:
            self.data, self._out = self._buffers.write(count)
            self._cplx = self.data.view(complex)
            self._index[0] = count
        self.data[:count] = fresh
        cp = self._cplx
        cp[count, 0] = anchor_z
        cp[count, 1] = anchor_v
        idx = self._index
        return cp[idx, 0], cp[idx, 1]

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

    def write(self, z: np.ndarray, v: np.ndarray) -> None:
        """Write back the bodies' rows of ``z``, ``v`` (as read: the anchor first, not written)."""
        cp, idx = self._cplx, self._bodies
        cp[idx, 0] = z[1:]
        cp[idx, 1] = v[1:]
        pb.set_space_bodies(self.space, _FIELDS, self._out)
