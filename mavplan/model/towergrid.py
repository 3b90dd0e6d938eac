"""A uniform grid over the towers' coverage discs, so a step tests only nearby towers.

Cell ``(ix, iy)`` covers ``[e0 + ix c, e0 + (ix+1) c) x [n0 + iy c, ...)``
and lists, in increasing tower index, every tower whose coverage disc
(``range_m`` plus a 1 m margin) touches the cell.  The candidates of a
position are a superset of the towers in range, in tower order, so a rollout
that tests the candidates with the exact range check applies the same fixes
in the same order as one that scans every tower.  A position outside the
grid is out of range of every tower.

CSR layout: ``cell_start`` (n_cells + 1,) int64, ``cell_towers`` (entries,)
int64; the candidates of cell ``k`` are
``cell_towers[cell_start[k]:cell_start[k + 1]]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

MARGIN_M = 1.0  # guards the cell index computation against rounding
MAX_CELLS = 1 << 21
MAX_ENTRIES = 1 << 23


@dataclass(frozen=True, eq=False)
class TowerGrid:
    e0_m: float
    n0_m: float
    cell_m: float
    nx: int
    ny: int
    cell_start: np.ndarray
    cell_towers: np.ndarray


def build_tower_grid(towers: np.ndarray) -> TowerGrid:
    """Grid for `towers` (T, 5): east_m, north_m, range_m, ... (see ModelParams)."""
    towers = np.ascontiguousarray(towers, dtype=np.float64)
    if towers.shape[0] == 0:
        return TowerGrid(0.0, 0.0, 1.0, 1, 1, np.zeros(2, dtype=np.int64), np.zeros(0, dtype=np.int64))
    reach = towers[:, 2] + MARGIN_M
    e0 = float(np.min(towers[:, 0] - reach))
    n0 = float(np.min(towers[:, 1] - reach))
    width = float(np.max(towers[:, 0] + reach)) - e0
    height = float(np.max(towers[:, 1] + reach)) - n0
    # half the median range: a cell's candidates are ~1.7x the towers in range
    cell = 0.5 * float(np.median(towers[:, 2]))
    while True:
        nx = max(1, math.ceil(width / cell))
        ny = max(1, math.ceil(height / cell))
        per_tower = np.ceil(2.0 * reach / cell) + 1.0
        entries = float(np.sum(per_tower * per_tower))
        if nx * ny <= MAX_CELLS and entries <= MAX_ENTRIES:
            break
        cell *= 1.5
    counts = np.zeros(nx * ny + 1, dtype=np.int64)
    _fill(towers, e0, n0, cell, nx, ny, counts, np.zeros(0, dtype=np.int64), False)
    cell_start = np.zeros(nx * ny + 1, dtype=np.int64)
    np.cumsum(counts[:-1], out=cell_start[1:])
    cell_towers = np.empty(int(cell_start[-1]), dtype=np.int64)
    cursor = cell_start.copy()
    _fill(towers, e0, n0, cell, nx, ny, cursor, cell_towers, True)
    return TowerGrid(e0, n0, cell, nx, ny, cell_start, cell_towers)


@njit(inline="always", cache=True, fastmath=False, error_model="numpy")
def grid_cell(e, n, e0, n0, inv_cell, nx, ny):
    """The cell of (e, n) [m] in a grid with corner (e0, n0), 1 / cell size `inv_cell` and nx x ny cells
    (as `TowerGrid`'s), or -1 outside the grid, where no tower is in range."""
    fx = (e - e0) * inv_cell
    fy = (n - n0) * inv_cell
    if 0.0 <= fx < nx and 0.0 <= fy < ny:
        return int(fy) * nx + int(fx)
    return -1


@njit(cache=True)
def _fill(towers, e0, n0, cell, nx, ny, cursor, cell_towers, write):
    """Count (write=False: cursor[k] += 1) or store (cursor[k] is the next slot) candidates per cell."""
    for j in range(towers.shape[0]):  # increasing j: each cell's list comes out sorted
        te = towers[j, 0]
        tn = towers[j, 1]
        reach = towers[j, 2] + MARGIN_M
        ix0 = max(0, int(math.floor((te - reach - e0) / cell)))
        ix1 = min(nx - 1, int(math.floor((te + reach - e0) / cell)))
        iy0 = max(0, int(math.floor((tn - reach - n0) / cell)))
        iy1 = min(ny - 1, int(math.floor((tn + reach - n0) / cell)))
        for iy in range(iy0, iy1 + 1):
            lo_n = n0 + iy * cell
            dn = max(lo_n - tn, 0.0, tn - (lo_n + cell))
            for ix in range(ix0, ix1 + 1):
                lo_e = e0 + ix * cell
                de = max(lo_e - te, 0.0, te - (lo_e + cell))
                if de * de + dn * dn <= reach * reach:
                    k = iy * nx + ix
                    if write:
                        cell_towers[cursor[k]] = j
                    cursor[k] += 1
