"""Cell-linked-list neighbour search with particles reordered by cell.

The grid has cells of side 2h / CELLS_PER_SUPPORT over the domain box. Its axes 0, 1, 2 are
the world axes in the order ``CellGrid.axes``: axis 2 (the slowest in memory) is the one with
the most cells, so that the symmetric pair loop can cut many slabs across it (see pair_loop),
and axis 0 (the fastest) the one with the next most, so that rows are long. Kernels receive
coordinates, velocities and cell counts in this order. Cell index
c = c0 + n0 (c1 + n1 c2), so the cells c0-reach..c0+reach of one (c1, c2) row are consecutive
and, once particles are sorted by cell, their particles form one contiguous index range: a
particle's neighbours lie in (2 reach + 1)^2 contiguous ranges (2 reach + 1 in 2D) per block,
read sequentially from memory.

The sort key puts moving particles (fluid and buffer) first, all in cell order, then the
walls in cell order, then the gone particles: key = c for moving particles, ncells + c for
walls, 2 ncells for gone. ``cell_start[c]..cell_start[c+1]`` is then the moving range of cell c
and ``cell_start[ncells + c]..cell_start[ncells + c + 1]`` its wall range. As in DualSPHysics,
a wall particle only visits moving ranges, so walls far from water cost nothing.

The sort is done once per time step, at t^n. The predictor and the Shepard filter reuse it at
positions that moved by at most dt |v| (about 0.03 h at Courant 0.3 and |v| <= c0/10). A pair
can only be missed if it came within 2h during that move from outside the search block; its
kernel weight is then below (dt |v| / h)^3 ~ 3e-5 of the peak, and because the block test
is symmetric in i and j the pair is missed by both, so momentum and mass stay conserved.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .state import GONE, WALL


#: Cells per kernel support along each axis: the search visits +-reach cells around a particle.
#: 1: cells of side 2h, a 3x3x3 block (216 h^3 of candidates), a particle's sources in 9 rows of
#: consecutive cells. Cells of side h (2, a 5x5x5 block, 125 h^3 in 25 rows) check fewer
#: candidates and were the faster on the bench scene's early, lattice-ordered flow, but in a
#: developed flow the rows' exits cost more than the extra candidates: on the pipe bend the
#: pair loop and the serial counting sort are faster with cells of side 2h, and the cell table
#: is 8x smaller (docs/performance.md). The larger block finds every pair the smaller one does
#: (on each axis [c - 2h, c + 4h] around a cell c of side 2h covers [c' - 2h, c' + 3h] around
#: either of the cells c' of side h inside it), so it misses no more of the pairs that come
#: within 2h between the sort and the predictor; calibration runs at 15, 7.5, 6 and 4.5 mm with
#: each grid agree within their own noise (docs/performance.md).
CELLS_PER_SUPPORT = 1


class CellGrid:
    """Geometry of the cell grid over the box [lo, hi]; ``cell_start`` has 2 ncells + 2 entries.

    ``axes[k]`` is the world axis (0 x, 1 y, 2 z) of grid axis k; ``n0, n1, n2`` are the cell
    counts along grid axes 0, 1, 2 and ``lo_grid`` the box corner in grid order.
    """

    def __init__(self, lo, hi, support: float, dims: int, reach: int = 1):
        self.lo = np.asarray(lo, dtype=np.float64)
        self.hi = np.asarray(hi, dtype=np.float64)
        if np.any(self.hi <= self.lo) and dims == 3:
            raise ValueError(f"domain box hi = {self.hi} must exceed lo = {self.lo}")
        self.reach = int(reach)
        self.cell_size = float(support) / self.reach
        extent = self.hi - self.lo
        counts = [max(1, int(math.ceil(e / self.cell_size))) for e in extent]
        if dims == 2:
            counts[1] = 1
        by_count = sorted(range(3), key=lambda a: (counts[a], a))  # ties keep z slowest
        self.axes = (by_count[1], by_count[0], by_count[2])
        self.n0, self.n1, self.n2 = (counts[a] for a in self.axes)
        self.lo_grid = self.lo[list(self.axes)].copy()
        self.ncells = self.n0 * self.n1 * self.n2
        self.cell_start = np.zeros(2 * self.ncells + 2, dtype=np.int32)
        #: 1 for each cell with a wall particle within +-reach cells along every axis, else 0
        #: (see :func:`cells_near_walls`); walls never move, so it is kept from sort to sort.
        self.near_walls = np.zeros(self.ncells, dtype=np.int8)
        self.near_walls_count = -1  # the number of walls it was made for (-1: not yet)

    def in_grid_order(self, xyz):
        """The three world-axis items of ``xyz`` in grid-axis order."""
        return tuple(xyz[a] for a in self.axes)

    def nbytes(self) -> int:
        return self.cell_start.nbytes + self.near_walls.nbytes


def cells_near_walls(cell_start, n0: int, n1: int, n2: int, reach: int) -> np.ndarray:
    """1 for every cell within +-reach cells (along each axis) of a cell holding a wall particle.

    A moving particle in any other cell has no wall within its search block, so the pair loops
    skip its wall rows (two cell-table reads and a loop set-up each). In the 4.5 mm pipe bend
    76% of the moving particles are that far from the walls. The sums do not change (those
    rows are empty). Made once: wall particles never move.
    """
    ncells = n0 * n1 * n2
    has_wall = (np.diff(cell_start[ncells: 2 * ncells + 1]) > 0).reshape(n2, n1, n0)
    near = has_wall.copy()
    for axis in range(3):  # a box dilation is three one-axis dilations in turn
        grown = near.copy()
        length = near.shape[axis]
        for shift in range(1, reach + 1):
            if shift >= length:
                break
            ahead = [slice(None)] * 3
            behind = [slice(None)] * 3
            ahead[axis], behind[axis] = slice(shift, None), slice(None, length - shift)
            grown[tuple(ahead)] |= near[tuple(behind)]
            grown[tuple(behind)] |= near[tuple(ahead)]
        near = grown
    return near.reshape(-1).astype(np.int8)


@njit(cache=True, inline="always")
def cell_key(i, x, y, z, kind, lo_x, lo_y, lo_z, inv_cell, ncx, ncy, ncz):
    """Sort key of particle i (see the module docstring); x, y, z in grid-axis order."""
    ncells = ncx * ncy * ncz
    if kind[i] == GONE:
        return 2 * ncells
    ix = min(max(int((x[i] - lo_x) * inv_cell), 0), ncx - 1)
    iy = min(max(int((y[i] - lo_y) * inv_cell), 0), ncy - 1)
    iz = min(max(int((z[i] - lo_z) * inv_cell), 0), ncz - 1)
    return ix + ncx * (iy + ncy * iz) + (ncells if kind[i] == WALL else 0)


@njit(parallel=True, cache=True)
def assign_cells(n, x, y, z, kind, lo_x, lo_y, lo_z, inv_cell, ncx, ncy, ncz, cell):
    """Sort key of each particle (see the module docstring); x, y, z in grid-axis order."""
    for i in prange(n):
        cell[i] = cell_key(i, x, y, z, kind, lo_x, lo_y, lo_z, inv_cell, ncx, ncy, ncz)


@njit(cache=True)
def counting_sort(n, cell, nkeys, cell_start, order):
    """Stable counting sort by key: order[k] is the old index of the k-th particle.

    Keys run over 0..nkeys; on return cell_start[k]..cell_start[k+1] is the index range of key k.
    cell_start[k + 1] serves as the write cursor of key k (it starts at the first slot of k and
    ends at the first slot of k + 1), so no cursor array is needed: the table has two entries
    per cell (moving, walls), 13 per particle on the bench scene with cells of side h and
    the air above the tank (under 2 with the default cells of side 2h), and copying it each
    step cost as much as the rest of the sort.
    """
    cell_start[:] = 0
    for i in range(n):
        cell_start[cell[i] + 1] += 1
    first = 0
    for k in range(nkeys + 1):
        count = cell_start[k + 1]
        cell_start[k + 1] = first
        first += count
    for i in range(n):
        slot = cell_start[cell[i] + 1]
        order[slot] = i
        cell_start[cell[i] + 1] = slot + 1


@njit(parallel=True, cache=True)
def gather_into(a, order, n, out, with_tail):
    """out[:n] = a[order[:n]], and out[n:] = a[n:] if ``with_tail``."""
    for k in prange(n):
        out[k] = a[order[k]]
    if with_tail:
        for k in prange(n, a.shape[0]):
            out[k] = a[k]


@njit(cache=True)
def occupied_length(kind):
    """1 + the index of the last particle that is not GONE (0 if all are)."""
    for i in range(kind.shape[0] - 1, -1, -1):
        if kind[i] != GONE:
            return i + 1
    return 0


def _no_lap(phase: str) -> None:
    pass


def sort_by_cell(state, grid: CellGrid, lap=None) -> None:
    """Reorder every carried array of ``state`` by cell and refresh ``grid.cell_start``.

    Only the slots up to the last particle that is not GONE take part: the rest are parked
    (the recycled inflow's pool, about half the slots of a pipe bend at spin-up), already at
    the end from the previous sort, and would cost as much to sort as the particles in use.

    Each array is gathered into the spare buffer of its dtype, which then takes its place on
    ``state`` while the old array becomes the spare: one pass over memory instead of a gather
    and a copy back. Of the parked tail only what a parked slot keeps
    (``ParticleState.PARKED_KEEPS``: its kind and pid) is copied into the spare; its other
    carried values are left as the spare held them, since whatever takes a slot from the pool
    writes them all (open_boundaries.place_particle). Copying every array's tail cost about a
    third of the reordering on the 7 mm bend (a third of its slots parked), and more while the
    pool outnumbers the slots in use (early in a pipe-bend run).
    Code must not keep a reference to a carried array across a sort.

    ``lap(phase)``, when given, is called after each part (Simulation's phase profile).
    """
    lap = lap or _no_lap
    n = occupied_length(state.kind)
    assign_cells(
        n, *grid.in_grid_order((state.x, state.y, state.z)), state.kind,
        *grid.lo_grid, 1.0 / grid.cell_size, grid.n0, grid.n1, grid.n2, state.cell,
    )
    lap("sort: cell keys")
    counting_sort(n, state.cell, 2 * grid.ncells, grid.cell_start, state.order)
    lap("sort: counting sort")
    spare = {np.dtype(np.float64): state.scratch, np.dtype(np.int8): state.scratch_i8,
             np.dtype(np.int32): state.scratch_i32}
    for name in state.CARRIED + ("cell",):
        a = getattr(state, name)
        gather_into(a, state.order, n, spare[a.dtype], name in state.PARKED_KEEPS)
        setattr(state, name, spare[a.dtype])
        spare[a.dtype] = a
    lap("sort: reorder arrays")
    state.scratch = spare[np.dtype(np.float64)]
    state.scratch_i8 = spare[np.dtype(np.int8)]
    state.scratch_i32 = spare[np.dtype(np.int32)]
    state.n_active = int(grid.cell_start[2 * grid.ncells])
    walls = int(grid.cell_start[2 * grid.ncells] - grid.cell_start[grid.ncells])
    if walls != grid.near_walls_count:  # the first sort (a scene never adds walls later)
        grid.near_walls = cells_near_walls(grid.cell_start, grid.n0, grid.n1, grid.n2, grid.reach)
        grid.near_walls_count = walls
