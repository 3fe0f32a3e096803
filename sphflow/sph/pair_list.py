"""The step's pair list: each destination's candidate sources, found once per time step.

The symmetric pair loop (:mod:`.pair_loop`) evaluates the rates twice per step, at t^n for the
predictor and at the predicted state for the corrector, over the same cell sort. Scanning the
cells for sources in each evaluation is most of its cost: with cells of side 2h a moving
destination scans about 100 candidates for about 15 sources within 2h (the developed 4.5 mm
bend), and about one candidate in six passes the support test, at random, so the branch that
skips the other five is mispredicted often (docs/performance.md, 2026-12-18 night). So the scan
is made once, at t^n, and keeps every source within the radius

    2h + s,    s = courant h / c_max * u_max,

where u_max is the largest speed of a moving particle and c_max the largest sound speed of a
fluid particle at t^n. The predictor moves each particle by (dt/2) u (the paper's Eq. 8), so
the separation of a pair changes by at most dt u_max before the corrector's evaluation; and dt
<= courant h / c_max, because the time step's signal speed is at least every fluid particle's
c (:func:`.integrator.time_step`). Every pair within 2h at the predicted state is therefore in
the list, and the corrector's evaluation finds exactly the pairs a scan of the same cells would
find, in the same order: the rates are the same bit for bit (tests/test_pair_list.py). With
XSPH the fluid moves at v + dv_xsph instead, whose largest value is known only after the
predictor's evaluation; the simulation checks it then (:meth:`PairList.covers`) and builds the
list again at the predicted state if it does not hold (:func:`largest_speed`).

The Shepard filter (:mod:`.shepard`) runs over the list too, at the end of a step. On those
steps the list is built with a skin of WHOLE_STEP_SKIN s, and reused only if twice the largest
move since t^n (:func:`largest_displacement`) is within it; else a list of radius 2h is built
at the present positions. Either way it holds every pair within 2h then, in the cells' order.

The scan writes without a branch per candidate, eight candidates at a time: their indices
within the radius are stored at the cursor, in order, and the cursor moves on by their count
(stream compaction, :mod:`.block_scan`). Which pairs
are candidates is the symmetric loop's rule (see pair_loop): the moving sources of the forward
half-shell and the wall sources of the whole block, each pair once. Buffer-buffer pairs are
listed too (the scan reads no kinds); the loop skips them.

Layout: each slab of the step's plan (pair_loop.plan_slabs) has its own region of ``sources``,
``slab_first[slab]`` to ``slab_limit[slab]``, sized from the sources its layers had in the
previous step; the destinations of a slab are contiguous, so destination i's sources are
``sources[ends[i - 1]:ends[i]]`` (``slab_first`` for the slab's first). Slabs are written by one
thread each, so the scan needs no colours. A region that would overflow is reported and the
scan is made again with every region twice as large (rare: the flow moves less than a cell
per step). Memory: int32 indices, 1.25 x 1.1 x the sources listed (about 60 bytes per active
particle in the 4.5 mm bend), and one int32 end per slot.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .block_scan import LANES, scan_row
from .state import BUFFER, FLUID, GONE

#: Capacity of each slab's region over the sources its layers listed in the previous step: the
#: flow moves less than a cell per step, and the inflow adds at most a slice of particles.
HEADROOM = 1.25
#: Capacity per moving particle when no previous count exists (the first step, a new plan's
#: first step after a restart): about twice what the developed flows list.
FIRST_GUESS_PER_PARTICLE = 24
#: Extra slots per region: a block of block_scan.LANES candidates is written before the cursor
#: is known, so a region needs a block's worth beyond what it keeps; the rest is headroom.
ROW_SLACK = 1024
#: The skin on a step that ends with the Shepard filter, relative to s: the filter then runs
#: over the step's list at t^(n+1), after the whole step has moved each particle by about
#: dt |v| (twice the predictor's half step), so the separations change by up to about 2 s; the
#: other 0.5 s allows the speeds to grow by a quarter within the step. The move is measured
#: before the list is reused (:func:`largest_displacement`), so a larger one only costs a fresh
#: list. Listing to 2h + 2.5 s instead of 2h + s (s is about 0.024h on the pipe bend) adds about
#: 5% to the list of that one step in 35.
WHOLE_STEP_SKIN = 2.5
#: Added to the radius 2h + s, relative to h, for the rounding of positions and of the skin.
ROUNDING = 1e-9


@njit(parallel=True, cache=True)
def largest_speed(n, kind, vx, vy, vz, dvx, dvy, dvz):
    """Largest speed of a moving particle among the first n: |v| for fluid and buffer, with
    the XSPH correction ``dv*`` added for fluid when given (None: compiled out). Walls do not
    move."""
    top = 0.0
    for i in prange(n):  # max is exact, so the threads' order does not change it
        k = kind[i]
        if k == FLUID or k == BUFFER:
            ux, uy, uz = vx[i], vy[i], vz[i]
            if dvx is not None and k == FLUID:
                ux += dvx[i]
                uy += dvy[i]
                uz += dvz[i]
            top = max(top, math.sqrt(ux * ux + uy * uy + uz * uz))
    return top


@njit(parallel=True, cache=True)
def largest_displacement(n, kind, x, y, z, x_n, y_n, z_n):
    """Largest distance a particle among the first n has moved from (x_n, y_n, z_n), removed
    (GONE) particles left out: twice it bounds how much any pair's separation has changed."""
    top = 0.0
    for i in prange(n):
        if kind[i] != GONE:
            dx, dy, dz = x[i] - x_n[i], y[i] - y_n[i], z[i] - z_n[i]
            top = max(top, math.sqrt(dx * dx + dy * dy + dz * dz))
    return top


@njit(parallel=True, cache=True)
def largest_fluid_sound(n, kind, sound):
    """Largest sound speed of a fluid particle among the first n; 0 without fluid."""
    top = 0.0
    for i in prange(n):
        if kind[i] == FLUID:
            top = max(top, sound[i])
    return top


@njit(parallel=True, fastmath=True, error_model="numpy", cache=True)
def list_sources(slab_edges, worker_start, slab_order, x, y, z, cell, cell_start, near_walls, n0, n1, n2, reach,
                 radius2, slab_first, slab_limit, sources, ends, layer_listed, slab_full):
    """Write each destination's candidate sources within sqrt(radius2) (module docstring).

    Worker w scans the slabs ``slab_order[worker_start[w]:worker_start[w + 1]]``; pass each
    colour's schedule in turn, or any schedule that takes each slab once. Coordinates are in
    the grid's axis order. ``layer_listed`` (int64, one per cell layer, zeroed by the caller)
    gets each destination's count of sources added to its layer's. ``slab_full[slab]`` (int8)
    is set to 1 for a slab whose region was too small (its list is incomplete), 0 otherwise.
    """
    layer = n0 * n1
    ncells = layer * n2
    inv_n0 = 1.0 / n0
    inv_n1 = 1.0 / n1
    for worker in prange(worker_start.shape[0] - 1):
        for q in range(worker_start[worker], worker_start[worker + 1]):
            slab = slab_order[q]
            # unsigned, so that numba adds no wrap-around for a negative index to each write
            cursor = np.uint64(slab_first[slab])
            limit = np.uint64(slab_limit[slab])
            full = False
            first_layer, last_layer = slab_edges[slab], slab_edges[slab + 1]
            for i in range(cell_start[first_layer * layer], cell_start[last_layer * layer]):
                c = cell[i]
                # (c0, c1, c2) of the cell by multiplying with the reciprocals of n0 and n1, not by
                # integer division: exact, as (c + 1/2) / n0 lies at least 1/(2 n0) from an integer,
                # far more than a double's rounding
                t = int((c + 0.5) * inv_n0)
                c2 = int((t + 0.5) * inv_n1)
                c0, c1 = c - t * n0, t - c2 * n1
                x_first, x_last = max(c0 - reach, 0), min(c0 + reach, n0 - 1)
                x_i, y_i, z_i = x[i], y[i], z[i]
                first_of_i = cursor
                n_sources = 2 if near_walls[c] else 1
                for source in range(n_sources):
                    offset = source * ncells
                    z_first = c2 if source == 0 else max(c2 - reach, 0)
                    for zc in range(z_first, min(c2 + reach, n2 - 1) + 1):
                        for yc in range(max(c1 - reach, 0), min(c1 + reach, n1 - 1) + 1):
                            if source == 0 and zc == c2 and yc < c1:
                                continue
                            row = offset + (zc * n1 + yc) * n0
                            j_first = cell_start[row + x_first]
                            if source == 0 and zc == c2 and yc == c1:  # own row: only what follows i
                                j_first = i + 1
                            j_end = cell_start[row + x_last + 1]
                            if cursor + np.uint64(j_end - j_first + LANES) > limit:
                                full = True
                            elif j_end > j_first:
                                cursor = scan_row(j_first, j_end, x_i, y_i, z_i, x, y, z, radius2, sources, cursor)
                ends[i] = cursor
                layer_listed[c2] += np.int64(cursor - first_of_i)
                if full:
                    break
            slab_full[slab] = 1 if full else 0


class PairList:
    """The step's list (module docstring): its arrays, its radius, and when it may be reused.

    Not carried in checkpoints: a step builds its own list, so a resumed run needs none.
    """

    def __init__(self):
        self.sources = np.zeros(0, dtype=np.int32)
        self.ends = np.zeros(0, dtype=np.int32)
        self.slab_first = np.zeros(1, dtype=np.int64)
        self.slab_limit = np.zeros(1, dtype=np.int64)
        self.layer_listed: np.ndarray | None = None  # sources per cell layer of the last build
        self.skin = -1.0  # s of the list built, [m]; -1: no list
        self.builds = 0

    def __getstate__(self):
        return {"layer_listed": self.layer_listed, "builds": self.builds}

    def __setstate__(self, d):
        self.__init__()
        self.layer_listed = d.get("layer_listed")
        self.builds = d.get("builds", 0)

    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.sources, self.ends, self.slab_first, self.slab_limit))

    def covers(self, moved: float) -> bool:
        """Whether the list still holds every pair within 2h once each pair's separation has
        changed by at most ``moved`` [m] since it was built."""
        return self.skin >= 0.0 and moved <= self.skin

    def _plan(self, slab_edges: np.ndarray, cell_start: np.ndarray, layer_cells: int, n_layers: int,
              growth: float) -> None:
        """Size each slab's region and place it in ``sources`` (grown, never shrunk)."""
        bounds = np.arange(n_layers + 1) * layer_cells
        listed = self.layer_listed
        if listed is None or len(listed) != n_layers:
            estimate = FIRST_GUESS_PER_PARTICLE * np.diff(cell_start[bounds]).astype(np.float64)
        else:
            estimate = HEADROOM * listed.astype(np.float64)
        cumulative = np.concatenate([[0.0], np.cumsum(estimate)])
        # the slack grows with the rest, so that repeated doubling always ends: a layer that
        # listed nothing last step and holds particles now gets room from it
        per_slab = np.ceil(growth * (cumulative[slab_edges[1:]] - cumulative[slab_edges[:-1]] + ROW_SLACK))
        limits = np.cumsum(per_slab.astype(np.int64))
        self.slab_limit = limits
        self.slab_first = np.concatenate([[0], limits[:-1]]).astype(np.int64)
        needed = int(limits[-1])
        if needed > np.iinfo(np.int32).max:
            raise MemoryError(f"pair list of {needed} sources exceeds the int32 indices it is built with")
        if self.sources.shape[0] < needed:
            self.sources = np.empty(int(needed * 1.1), dtype=np.int32)

    def build(self, slab_edges, slab_schedule, xyz_grid, cell, cell_start, near_walls, grid_shape, reach: int,
              h: float, skin: float, n_total: int) -> None:
        """List every candidate source within 2h + ``skin`` of each moving destination.

        ``slab_schedule`` is the step's ((worker_start, slab_order) per colour), ``xyz_grid``
        the coordinates in the grid's axis order and ``grid_shape`` (n0, n1, n2).
        """
        n0, n1, n2 = grid_shape
        if self.ends.shape[0] < n_total:
            self.ends = np.zeros(n_total, dtype=np.int32)
        radius = 2.0 * h + skin + ROUNDING * h
        growth = 1.0
        while True:
            self._plan(slab_edges, cell_start, n0 * n1, n2, growth)
            listed = np.zeros(n2, dtype=np.int64)
            full = np.zeros(len(slab_edges) - 1, dtype=np.int8)
            for worker_start, slab_order in slab_schedule:
                list_sources(
                    slab_edges, worker_start, slab_order, *xyz_grid, cell, cell_start, near_walls, n0, n1, n2, reach,
                    radius * radius, self.slab_first, self.slab_limit, self.sources, self.ends, listed, full)
            if not full.any():
                break
            growth *= 2.0
        self.layer_listed = listed
        self.skin = skin
        self.builds += 1
