"""BlockSet.near on a large level looks the blocks up in a grid (contact.BlockGrid): it must give
exactly what scanning every block gives, in the same order (the push-out's ties go to the first
block), for any box: inside, across and outside the level, degenerate, huge and not finite."""
from __future__ import annotations

import math

import numpy as np
import pytest

from rope_sim.core.ropes import contact
from rope_sim.core.ropes.contact import BlockGrid, BlockSet


class _Block:
    def __init__(self, x0, y0, x1, y1):
        self.x0, self.y0, self.x1, self.y1 = x0, y0, x1, y1


def scan(bs: BlockSet, lo_x, lo_y, hi_x, hi_y) -> np.ndarray:
    return np.flatnonzero((bs.x0 < hi_x) & (bs.x1 > lo_x) & (bs.y0 < hi_y) & (bs.y1 > lo_y))


def random_level(rng, k: int, tile: float = 0.32) -> list[_Block]:
    """Blocks on a tile lattice (shared edges, as merged tiles have) plus long floors and walls."""
    out = []
    for _ in range(k):
        c, r = rng.integers(0, 400, 2)
        w, h = rng.integers(1, 6, 2)
        out.append(_Block(c * tile, r * tile, (c + w) * tile, (r + h) * tile))
    out.append(_Block(0.0, -tile, 400 * tile, 0.0))  # a floor across the whole level
    out.append(_Block(-tile, 0.0, 0.0, 400 * tile))  # a wall up its whole height
    return out


def boxes(rng, n: int, span: float):
    for _ in range(n):
        lo = rng.uniform(-0.2 * span, 1.1 * span, 2)
        size = rng.choice([0.0, 0.01, 1.0, 3.0, 10.0, 0.5 * span, 2 * span])
        yield lo[0], lo[1], lo[0] + size * rng.uniform(0.2, 1.0), lo[1] + size * rng.uniform(0.2, 1.0)
    tile = 0.32
    yield 10 * tile, 10 * tile, 20 * tile, 20 * tile  # edges exactly on block edges
    yield 2.0, 2.0, 2.0, 2.0  # a point on a cell boundary
    yield -1e308, -1e308, 1e308, 1e308  # huge
    yield -math.inf, -math.inf, math.inf, math.inf
    yield math.nan, 0.0, 5.0, 5.0
    yield 5.0, 5.0, 1.0, 1.0  # inverted
    yield 1e6, 1e6, 1e6 + 1, 1e6 + 1  # far outside


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_grid_gives_what_a_scan_of_every_block_gives(seed):
    rng = np.random.default_rng(seed)
    bs = BlockSet(random_level(rng, 3000))
    assert bs._grid is not None  # (a level this large uses the grid)
    for box in boxes(rng, 400, 400 * 0.32):
        got, want = bs.near(*box), scan(bs, *box)
        assert got.tolist() == want.tolist(), box


def test_cells_hold_every_block_they_touch_and_no_other():
    rng = np.random.default_rng(7)
    blocks = random_level(rng, 500)
    bs = BlockSet(blocks)
    g = bs._grid
    for cell in rng.integers(0, g.nx * g.ny, 200):
        i, j = cell % g.nx, cell // g.nx
        listed = g.blocks[g.start[cell]:g.start[cell + 1]].tolist()
        lo_x, lo_y = g.ox + i * g.cell, g.oy + j * g.cell
        hi_x, hi_y = lo_x + g.cell, lo_y + g.cell
        inside = [b for b in range(len(blocks)) if math.floor((bs.x0[b] - g.ox) / g.cell) <= i
                  <= math.floor((bs.x1[b] - g.ox) / g.cell) and math.floor((bs.y0[b] - g.oy) / g.cell) <= j
                  <= math.floor((bs.y1[b] - g.oy) / g.cell)]
        assert listed == inside, (cell, lo_x, lo_y, hi_x, hi_y)


def test_a_small_level_scans_and_a_huge_one_gets_larger_cells():
    assert BlockSet([_Block(0.0, 0.0, 1.0, 1.0)] * (contact.GRID_MIN_BLOCKS - 1))._grid is None
    wide = np.array([[0.0, 1e5], [0.0, 0.0], [1.0, 1e5 + 1.0], [1.0, 1.0]])  # 100 km apart
    g = BlockGrid(wide)
    assert g.nx * g.ny <= contact.GRID_MAX_CELLS and g.cell > contact.GRID_CELL
    assert g.near(1e5 - 0.5, 0.2, 1e5 + 0.5, 0.8).tolist() == [1]
