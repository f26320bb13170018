"""A chain at rest repeats its substep: the same state in gives the same state out.

Once a hanging chain has settled, pymunk hands each substep the state the last one wrote, moved by
gravity, and the projection puts it back where it was: the substep is a fixed point. RestMemo keeps
the last settling substep's input and result, and while pymunk hands back that input again (to
within what the settling projection itself resolves) and nothing that enters the substep changed
(``key``: the step, the rope's parameters, the avatar's mass and footing), the rope writes the
result back without solving again. Writing the same result makes the next input the same again,
so a resting chain costs a read and a write per substep; the world then skips whole frames
(World._frame_repeats).
"""
from __future__ import annotations

import numpy as np

from . import chain_solver


class RestMemo:
    def __init__(self) -> None:
        self._memo: tuple | None = None
        self.hits = 0  # substeps in a row that reused the memo

    @property
    def empty(self) -> bool:
        """Whether no settled substep is kept."""
        return self._memo is None

    def clear(self) -> None:
        self._memo = None
        self.hits = 0

    def store(self, key: tuple, x: np.ndarray, v: np.ndarray, xn: np.ndarray, vn: np.ndarray,
              tol_x: float, tol_v: float) -> None:
        """Keep a settling substep: its input (x, v as pymunk left them) and result (xn, vn)."""
        self._memo = (key, x.copy(), v.copy(), xn.copy(), vn.copy(), tol_x, tol_v)
        self.hits = 0

    def recall(self, key: tuple, x: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The stored result if this substep's input is the stored one, else None (and forget it)."""
        m = self._memo
        if m is not None and m[0] == key and len(x) == len(m[1]) and chain_solver.states_close(
                x, v, m[1], m[2], m[5], m[6]):
            self.hits += 1
            return m[3], m[4]
        self.clear()
        return None
