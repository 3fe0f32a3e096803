"""The CUDA backend (numerics.backend = "cuda"): the time step of :mod:`.simulation` on one GPU.

Needs the numba-cuda package (``pip install -e '.[cuda]'``). :class:`CudaSimulation` is what
:func:`.backend.new_simulation` returns when ``numerics.backend == "cuda"``; it keeps the
particle state of :class:`.state.ParticleState` (same arrays, same order, float64) in device
memory and runs the same step: remove lost fluid, sort by cell, save t^n, rates, time step,
predictor, rates, corrector, remove lost fluid, Shepard filter every N steps, post-step hooks.

Same physics, not a second copy: each kernel below runs one thread per particle and calls the
per-particle body of the CPU loop (equations.fluid_particle, wall_particle, shepard_particle;
integrator.save_particle, predict_particle, correct_particle, particle_time_steps,
check_particle; eos.tait_terms*; neighbours.cell_key), compiled from the same Python source as
CUDA device functions by :func:`device_function`. The @njit dispatchers themselves cannot be
called from a CUDA kernel (numba-cuda types only its own device functions there), hence the
recompilation of their ``py_func``. What is written here is only what a GPU does differently:
the loops (a thread per particle instead of prange), the reductions and the sort.

- Rates: the gather form (sphflow.sph.equations), one thread per particle summing over the
  sources in its (2 reach + 1)^3 neighbour cells; every thread writes only its own particle,
  so there are no write conflicts and no atomics on the rates. (The CPU's default symmetric
  loop writes both particles of a pair, which on a GPU would need atomics on every rate.)
  Walls also get zero acceleration and viscous rate, as in the CPU's symmetric loop.
- Cell sort: a counting sort on the device. Keys (neighbours.cell_key), counts with an atomic
  add per particle into the cell table, an inclusive scan of the table (cell_start), a scatter
  with an atomic cursor per key, then each key's range is put back into ascending old index
  (an insertion sort per cell: a cell of side 2h holds about 8 particles). Gone particles, which may
  be half the slots (the recycled inflow's pool), take their slot from a scan of a gone flag
  instead, already in order. The result is the stable order of the CPU's counting sort, so the
  device holds the particles in the same slots as the CPU backend would.
- Time step: a min-reduction on the device (shared memory per block, an atomic min per block);
  only the two limits come back to the host. Pair and lost-particle counts are summed on the
  device and read once per step.
- Post-step hooks. The open boundaries (open_boundaries.PlaneOutflow and BufferInflow) run on
  the device: kernels that call their per-particle bodies (is_past_outflow, integrator.mark_gone,
  is_released, place_particle), with the hooks' own host bookkeeping (BufferInflow.advance: which slices are
  due; check_pool; slice_z) deciding what they do. New slices take the first GONE slots in index
  order, found by a scan of a GONE flag, as np.flatnonzero does on the CPU, so the slots match.
  Only a count per hook comes back (particles released, particles out), and a due slice's
  template (a few dozen numbers) goes up. Any other hook (the
  gauge-depth match) runs on the host and reads ``sim.state`` when it needs it, which copies the
  state then and only then (below): the gauge match reads it once per gauge reading.
- Probes and every other reader of ``sim.state`` get the host state copied back at that
  moment (the property :attr:`CudaSimulation.state`), i.e. only when a sample, a gauge reading or
  a checkpoint is due; a reader may change the host state (a checkpoint restore, a column change
  of the gauge match, a test), so the carried arrays go back to the device before the next
  kernel. A step with no reader copies no particle data either way, in any scene; what crosses
  in every step is a handful of scalars (the sort's two counts, the two time-step limits, the
  three counters, a count per open boundary). ``host_copies`` and ``device_copies`` count the
  state's copies (tests/test_cuda_backend.py checks them against the samples due).

float64 throughout, as on the CPU. Under numba's CUDA simulator (NUMBA_ENABLE_CUDASIM=1) the
same kernels run as Python on the CPU (slowly): that is how the tests check them against the
CPU backend without a GPU (tests/test_cuda_backend.py).
"""

from __future__ import annotations

import math
import time as _time
import types

import numpy as np
from numba import cuda, float64, int32, int64
from numba.core.registry import CPUDispatcher

from ..config import check_backend
from . import eos, equations, integrator, neighbours, open_boundaries
from .open_boundaries import BufferInflow, PlaneOutflow
from .simulation import NumericalFailure, Simulation
from .state import FLUID, GONE, ParticleState

#: Whether the kernels run in numba's CUDA simulator (NUMBA_ENABLE_CUDASIM=1).
SIMULATOR = type(cuda.get_current_device()).__name__ == "FakeCUDADevice"

#: Most blocks a launch asks for: on a GPU, enough for one thread per item. The simulator runs
#: each simulated thread as a Python thread, and starting threads is most of its cost, so there
#: every kernel gets 3 small blocks whose threads loop over many items: every kernel is written
#: as a grid-stride loop (item i, i + grid size, ...), which on a GPU launched this way is one
#: item per thread. Three, not one, so that the simulator also runs the paths that join blocks
#: (the scan's tile offsets and its recursion, the atomic per-block reductions).
MAX_BLOCKS = 3 if SIMULATOR else None


#: Threads per block of every kernel (a power of two: the reductions halve it); few in the
#: simulator, for the reason above.
BLOCK = 16 if SIMULATOR else 128


_DEVICE_FUNCTIONS: dict = {}


def device_function(fn):
    """The CUDA device function compiled from the Python source of the @njit function ``fn``.

    The source's globals that are other @njit functions (kernel_value inside fluid_particle,
    ...) are replaced by their own device functions, recursively; everything else (constants such
    as FLUID, ETA2_COEF, the math module) is the module's own. One device function per @njit
    function, made once.
    """
    if fn in _DEVICE_FUNCTIONS:
        return _DEVICE_FUNCTIONS[fn]
    source = fn.py_func
    namespace = dict(source.__globals__)
    for name in source.__code__.co_names:
        if isinstance(namespace.get(name), CPUDispatcher):
            namespace[name] = device_function(namespace[name])
    clone = types.FunctionType(source.__code__, namespace, source.__name__, source.__defaults__,
                               source.__closure__)
    clone.__qualname__, clone.__module__, clone.__doc__ = source.__qualname__, source.__module__, source.__doc__
    compiled = cuda.jit(device=True)(clone)
    _DEVICE_FUNCTIONS[fn] = compiled
    return compiled


fluid_particle = device_function(equations.fluid_particle)
wall_particle = device_function(equations.wall_particle)
shepard_particle = device_function(equations.shepard_particle)
save_particle = device_function(integrator.save_particle)
predict_particle = device_function(integrator.predict_particle)
correct_particle = device_function(integrator.correct_particle)
particle_time_steps = device_function(integrator.particle_time_steps)
check_particle = device_function(integrator.check_particle)
tait_terms_gamma7 = device_function(eos.tait_terms_gamma7)
tait_terms = device_function(eos.tait_terms)
cell_key = device_function(neighbours.cell_key)
is_released = device_function(open_boundaries.is_released)
is_past_outflow = device_function(open_boundaries.is_past_outflow)
mark_gone = device_function(integrator.mark_gone)
place_particle = device_function(open_boundaries.place_particle)

LEFT_DOMAIN, BAD_DENSITY = integrator.LEFT_DOMAIN, integrator.BAD_DENSITY

# Counters summed on the device during a step, read and cleared at its end.
PAIRS, LEFT, BAD = 0, 1, 2


# ------------------------------------------------------------------------------ kernels


@cuda.jit
def k_pressure(n, rho, rho0, tait_b, gamma, c0, p_over_rho2, sound):
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        if gamma == 7.0:
            p, c = tait_terms_gamma7(rho[i], rho0, tait_b, c0)
        else:
            p, c = tait_terms(rho[i], rho0, tait_b, gamma, c0)
        p_over_rho2[i] = p
        sound[i] = c


@cuda.jit
def k_rates(n_moving, n_active, x, y, z, vx, vy, vz, rho, mass, kind, p_over_rho2, sound, cell, cell_start,
            near_walls, grid, h, sigma, alpha, gravity, ax, ay, az, drho, visc_rate, inv_w_dp, xsph_eps,
            xsph_dvx, xsph_dvy, xsph_dvz, counts):
    """Moving particles: fluid_particle; walls: wall_particle and zero acceleration."""
    for i in range(cuda.grid(1), n_active, cuda.gridsize(1)):
        if i < n_moving:
            counts[i] = fluid_particle(i, x, y, z, vx, vy, vz, rho, mass, kind, p_over_rho2, sound, cell, cell_start,
                                       near_walls, grid, h, sigma, alpha, gravity, ax, ay, az, drho, visc_rate,
                                       inv_w_dp, xsph_eps, xsph_dvx, xsph_dvy, xsph_dvz)
        else:
            counts[i] = wall_particle(i, x, y, z, vx, vy, vz, mass, cell, cell_start, grid[0], grid[1], grid[2],
                                      grid[3], h, sigma, drho)
            ax[i] = 0.0
            ay[i] = 0.0
            az[i] = 0.0
            visc_rate[i] = 0.0
            if xsph_dvx is not None:
                xsph_dvx[i] = 0.0
                xsph_dvy[i] = 0.0
                xsph_dvz[i] = 0.0


@cuda.jit
def k_sum_into(n, values, out, slot):
    """out[slot] += sum(values[:n]): a tree sum per block, one atomic add per block."""
    partial = cuda.shared.array(BLOCK, int64)
    tid = cuda.threadIdx.x
    total = 0
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        total += values[i]
    partial[tid] = total
    cuda.syncthreads()
    step = BLOCK // 2
    while step > 0:
        if tid < step:
            partial[tid] += partial[tid + step]
        cuda.syncthreads()
        step //= 2
    if tid == 0:
        cuda.atomic.add(out, slot, partial[0])


@cuda.jit
def k_count_kind(n, kind, wanted, out):
    """out[0] += number of i < n with kind[i] == wanted."""
    partial = cuda.shared.array(BLOCK, int64)
    tid = cuda.threadIdx.x
    total = 0
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        if kind[i] == wanted:
            total += 1
    partial[tid] = total
    cuda.syncthreads()
    step = BLOCK // 2
    while step > 0:
        if tid < step:
            partial[tid] += partial[tid + step]
        cuda.syncthreads()
        step //= 2
    if tid == 0:
        cuda.atomic.add(out, 0, partial[0])


@cuda.jit
def k_time_step(n, kind, ax, ay, az, sound, visc_rate, h, out):
    """out[0], out[1] = min over fluid of the force and sound/viscous limits (integrator.time_step)."""
    force = cuda.shared.array(BLOCK, float64)
    acoustic = cuda.shared.array(BLOCK, float64)
    tid = cuda.threadIdx.x
    f = math.inf
    s = math.inf
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        f_i, s_i = particle_time_steps(i, kind, ax, ay, az, sound, visc_rate, h)
        f = min(f, f_i)
        s = min(s, s_i)
    force[tid] = f
    acoustic[tid] = s
    cuda.syncthreads()
    step = BLOCK // 2
    while step > 0:
        if tid < step:
            force[tid] = min(force[tid], force[tid + step])
            acoustic[tid] = min(acoustic[tid], acoustic[tid + step])
        cuda.syncthreads()
        step //= 2
    if tid == 0:
        cuda.atomic.min(out, 0, force[0])
        cuda.atomic.min(out, 1, acoustic[0])


@cuda.jit
def k_save(n, x, y, z, vx, vy, vz, rho, x_n, y_n, z_n, vx_n, vy_n, vz_n, rho_n):
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        save_particle(i, x, y, z, vx, vy, vz, rho, x_n, y_n, z_n, vx_n, vy_n, vz_n, rho_n)


@cuda.jit
def k_predict(n, kind, half_dt, x, y, z, vx, vy, vz, rho, x_n, y_n, z_n, vx_n, vy_n, vz_n, rho_n,
              ax, ay, az, drho, rho_floor, xsph_dvx, xsph_dvy, xsph_dvz):
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        predict_particle(i, kind, half_dt, x, y, z, vx, vy, vz, rho, x_n, y_n, z_n, vx_n, vy_n, vz_n, rho_n,
                         ax, ay, az, drho, rho_floor, xsph_dvx, xsph_dvy, xsph_dvz)


@cuda.jit
def k_correct(n, kind, half_dt, x, y, z, vx, vy, vz, rho, x_n, y_n, z_n, vx_n, vy_n, vz_n, rho_n,
              ax, ay, az, drho, rho_floor, xsph_dvx, xsph_dvy, xsph_dvz):
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        correct_particle(i, kind, half_dt, x, y, z, vx, vy, vz, rho, x_n, y_n, z_n, vx_n, vy_n, vz_n, rho_n,
                         ax, ay, az, drho, rho_floor, xsph_dvx, xsph_dvy, xsph_dvz)


@cuda.jit
def k_remove_lost(n, kind, x, y, z, vx, vy, vz, lo_x, lo_y, lo_z, hi_x, hi_y, hi_z, rho, rho_min, rho_max, counters):
    """integrator.check_particle for every particle; the (rare) removals are counted atomically."""
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        found = check_particle(i, kind, x, y, z, vx, vy, vz, lo_x, lo_y, lo_z, hi_x, hi_y, hi_z, rho, rho_min,
                               rho_max)
        if found == LEFT_DOMAIN:
            cuda.atomic.add(counters, LEFT, 1)
        elif found == BAD_DENSITY:
            cuda.atomic.add(counters, BAD, 1)


@cuda.jit
def k_shepard(n, x, y, z, rho, mass, kind, cell, cell_start, grid, h, sigma, rho_new):
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        shepard_particle(i, x, y, z, rho, mass, kind, cell, cell_start, grid[0], grid[1], grid[2], grid[3], h, sigma,
                         rho_new)


@cuda.jit
def k_copy(n, source, target):
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        target[i] = source[i]


@cuda.jit
def k_fill(n, a, value):
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        a[i] = value


@cuda.jit
def k_assign_cells(n, x, y, z, kind, lo_x, lo_y, lo_z, inv_cell, ncx, ncy, ncz, cell, cell_start, gone):
    """Key of each particle; counts of each key but the gone one into cell_start[key + 1]; the
    gone flag (1 or 0) for the scan that orders gone particles."""
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        key = cell_key(i, x, y, z, kind, lo_x, lo_y, lo_z, inv_cell, ncx, ncy, ncz)
        cell[i] = key
        if key == 2 * ncx * ncy * ncz:
            gone[i] = 1
        else:
            gone[i] = 0
            cuda.atomic.add(cell_start, key + 1, 1)


@cuda.jit
def k_scan_tiles(a, n, items, tile_sums):
    """Inclusive scan of each block's tile of a[:n] (BLOCK threads, ``items`` consecutive entries
    each: a serial sum per thread, a Hillis-Steele scan of the sums in shared memory, a serial
    pass that writes the prefixes); the tile's total goes to tile_sums[block]."""
    part = cuda.shared.array(BLOCK, int32)
    tid = cuda.threadIdx.x
    first = (cuda.blockIdx.x * BLOCK + tid) * items
    last = min(first + items, n)
    total = 0
    for j in range(first, last):
        total += a[j]
    part[tid] = total
    cuda.syncthreads()
    offset = 1
    while offset < BLOCK:
        t = part[tid - offset] if tid >= offset else 0
        cuda.syncthreads()
        part[tid] += t
        cuda.syncthreads()
        offset *= 2
    running = part[tid] - total
    for j in range(first, last):
        running += a[j]
        a[j] = running
    if tid == BLOCK - 1:
        tile_sums[cuda.blockIdx.x] = part[tid]


@cuda.jit
def k_add_tile_offsets(a, n, items, tile_sums):
    b = cuda.blockIdx.x
    if b > 0:
        tile = BLOCK * items
        for j in range(b * tile + cuda.threadIdx.x, min((b + 1) * tile, n), BLOCK):
            a[j] += tile_sums[b - 1]


@cuda.jit
def k_scatter(n, cell, gone_key, cell_start, gone_rank, cursor, order):
    """order[slot] = i: moving and wall particles take the next slot of their key (atomic
    cursor, order fixed by k_stabilise), gone particles the slot of their rank among the gone."""
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        key = cell[i]
        if key == gone_key:
            slot = cell_start[gone_key] + gone_rank[i] - 1
        else:
            slot = cuda.atomic.add(cursor, key, 1)
        order[slot] = i


@cuda.jit
def k_stabilise(n_keys, cell_start, order):
    """Each key's slots back into ascending old index (insertion sort: a few per cell)."""
    for k in range(cuda.grid(1), n_keys, cuda.gridsize(1)):
        first = cell_start[k]
        last = cell_start[k + 1]
        for a in range(first + 1, last):
            v = order[a]
            b = a - 1
            while b >= first and order[b] > v:
                order[b + 1] = order[b]
                b -= 1
            order[b + 1] = v


@cuda.jit
def k_gather(n, source, order, target):
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        target[i] = source[order[i]]


@cuda.jit
def k_sort_figures(cell_start, ncells, out):
    """out = (moving count, active count): cell_start[ncells], cell_start[2 ncells]."""
    if cuda.grid(1) == 0:
        out[0] = cell_start[ncells]
        out[1] = cell_start[2 * ncells]


@cuda.jit
def k_outflow(n, kind, x, y, z, vx, vy, vz, px, py, pz, nx, ny, nz, out):
    """open_boundaries.remove_outflow: out[0] += fluid past the outflow plane, now GONE."""
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        if is_past_outflow(kind[i], x[i], y[i], z[i], px, py, pz, nx, ny, nz):
            mark_gone(i, kind, vx, vy, vz)
            cuda.atomic.add(out, 0, 1)


@cuda.jit
def k_release(n, kind, x, x_in, out):
    """open_boundaries.release_buffer: out[0] += buffer particles at or past x_in, now FLUID."""
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        if is_released(kind[i], x[i], x_in):
            kind[i] = FLUID
            cuda.atomic.add(out, 0, 1)


@cuda.jit
def k_gone_flags(n, kind, flag):
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        flag[i] = 1 if kind[i] == GONE else 0


@cuda.jit
def k_place_slices(n, kind, rank, per_slice, wanted, x_slices, template_y, z_values, template_rho, velocity,
                   velocity_z, mass_value, x, y, z, vx, vy, vz, rho, mass):
    """BufferInflow._place_slices: the j-th GONE slot in index order (rank[i] = j + 1, an inclusive
    scan of the GONE flags) takes particle j % per_slice of slice j // per_slice, for j < wanted,
    as np.flatnonzero(kind == GONE)[:wanted] does on the CPU; z_values[j] is that particle's z."""
    for i in range(cuda.grid(1), n, cuda.gridsize(1)):
        if kind[i] == GONE:
            j = rank[i] - 1
            if j < wanted:
                m = j // per_slice
                t = j - m * per_slice
                place_particle(i, x_slices[m], template_y[t], z_values[j], template_rho[t], velocity, velocity_z,
                               mass_value, x, y, z, vx, vy, vz, rho, mass, kind)


def blocks(n: int) -> int:
    wanted = max(1, (int(n) + BLOCK - 1) // BLOCK)
    return wanted if MAX_BLOCKS is None else min(wanted, MAX_BLOCKS)


def device_name() -> str:
    """The name of the GPU numba-cuda uses, or the simulator's."""
    if SIMULATOR:
        return "CUDA simulator (NUMBA_ENABLE_CUDASIM=1, kernels run as Python on the CPU)"
    name = cuda.get_current_device().name
    return name.decode() if isinstance(name, bytes) else str(name)


# ------------------------------------------------------------------------------ the simulation

#: The per-particle arrays the device holds (besides its scratch): what ``sync_to_host`` copies.
STEP_ARRAYS = ("cell", "x_n", "y_n", "z_n", "vx_n", "vy_n", "vz_n", "rho_n", "ax", "ay", "az", "drho", "visc_rate",
               "p_over_rho2", "sound")
XSPH_ARRAYS = ("xsph_dvx", "xsph_dvy", "xsph_dvz")


class CudaSimulation(Simulation):
    """:class:`.simulation.Simulation` with its steps on the GPU (see the module docstring).

    ``state`` is the host copy, brought up to date when it is read; ``sync_to_host()`` does
    that explicitly. The pair loop is always the gather form (``pair_loop`` is "gather").
    """

    def __init__(self, state: ParticleState, lo, hi, dims, fluid, numerics, pair_loop: str = "gather"):
        check_backend(numerics)  # before anything touches the device
        self._host = state
        self._d: dict = {}
        self._host_touched = True  # the host holds the newest state: copy it up before computing
        self._device_newer = False  # the device holds a newer state than the host
        self._n_active = state.n_active
        self._n_moving = 0
        self.host_copies = 0
        """Copies of the particle state from the device to the host (:meth:`sync_to_host`): one per
        read of ``state`` while the device is ahead, i.e. per probe sample, gauge reading,
        checkpoint or other host reader; none in a step that has no reader."""
        self.device_copies = 0
        """Copies of the particle state from the host to the device: the first, and one after
        each host read (the reader may have changed it)."""
        super().__init__(state, lo, hi, dims, fluid, numerics, pair_loop="gather")

    # ------------------------------------------------------------- host <-> device

    @property
    def state(self) -> ParticleState:
        """The particle state on the host, copied back from the device if it is newer there.

        The caller may change it, so its carried arrays go back to the device before the next
        kernel runs. Post-step hooks that run on the host read it the same way, so a hook that
        does not read it in a step (the gauge match between its readings) costs no copy.
        """
        if self._device_newer:
            self.sync_to_host()
        self._host_touched = True
        return self._host

    @state.setter
    def state(self, value: ParticleState) -> None:
        self._host = value
        self._host_touched = True

    @property
    def n_active(self) -> int:
        return self._n_active

    @property
    def n_total(self) -> int:
        return self._host.n_total

    def _host_names(self):
        return ParticleState.CARRIED + STEP_ARRAYS + (XSPH_ARRAYS if self.xsph else ())

    def _upload(self, names) -> None:
        h, d = self._host, self._d
        for name in names:
            a = getattr(h, name)
            if name in d and d[name].shape == a.shape:
                d[name].copy_to_device(a)
            else:
                d[name] = cuda.to_device(a)
        h.n_active = self._n_active = int(h.n_active)

    def _download(self, names) -> None:
        h, d = self._host, self._d
        for name in names:
            setattr(h, name, d[name].copy_to_host())
        h.n_active = self._n_active

    def _ensure_device(self) -> None:
        """Copy the host state up if it may have changed; allocate the device's own arrays once.

        The first time (and after a checkpoint is restored, or the slots change) every array
        and the cell tables go up. After a host read only the carried arrays do: the step
        recomputes every other array (cell keys and table in the sort, the t^n copies in the
        save, the EOS terms and rates in each force evaluation) before it reads it.
        """
        if not self._host_touched:
            return
        h, d, g = self._host, self._d, self.grid
        n = h.n_total
        full = "order" not in d or d["order"].shape[0] != n or any(k not in d for k in self._host_names())
        self.device_copies += 1
        if not full:
            self._upload(ParticleState.CARRIED)
            self._host_touched = False
            return
        self._upload(self._host_names())
        d["cell_start"] = cuda.to_device(g.cell_start)
        d["near_walls"] = cuda.to_device(g.near_walls)
        self._near_walls_count = g.near_walls_count
        if "order" not in d or d["order"].shape[0] != n:
            d["order"] = cuda.device_array(n, dtype=np.int32)
            d["counts"] = cuda.device_array(n, dtype=np.int32)
            d["gone"] = cuda.device_array(n, dtype=np.int32)
            d["spare_f8"] = cuda.device_array(n, dtype=np.float64)
            d["spare_i1"] = cuda.device_array(n, dtype=np.int8)
            d["spare_i4"] = cuda.device_array(n, dtype=np.int32)
            d["cursor"] = cuda.device_array(2 * g.ncells + 1, dtype=np.int32)
            d["counters"] = cuda.to_device(np.zeros(3, dtype=np.int64))
            d["limits"] = cuda.device_array(2, dtype=np.float64)
            d["figures"] = cuda.device_array(2, dtype=np.int32)
            d["fluid"] = cuda.device_array(1, dtype=np.int64)
            d["hook_count"] = cuda.device_array(1, dtype=np.int64)
        self._host_touched = False

    def sync_to_host(self) -> None:
        """Copy every per-particle array, the cell table and the counts back to ``self._host``."""
        if not self._d or not self._device_newer:
            return
        self._download(self._host_names())
        g = self.grid
        g.cell_start = self._d["cell_start"].copy_to_host()
        g.near_walls = self._d["near_walls"].copy_to_host()
        g.near_walls_count = self._near_walls_count
        self._device_newer = False
        self.host_copies += 1

    def __getstate__(self):
        """For a checkpoint: the host state brought up to date, without the device's arrays."""
        self.sync_to_host()
        d = self.__dict__.copy()
        d["_d"] = {}
        d["_host_touched"] = True
        d["_device_newer"] = False
        return d

    def __setstate__(self, d):
        check_backend(d["numerics"])
        d.pop("_in_hooks", None)  # a checkpoint of an earlier version
        d.setdefault("host_copies", 0)
        d.setdefault("device_copies", 0)
        self.__dict__.update(d)

    def nbytes(self) -> int:
        """Device memory held by the particle arrays, the scratch arrays and the cell tables."""
        self._ensure_device()
        return int(sum(a.nbytes for a in self._d.values()))

    # ------------------------------------------------------------- one step

    def _scan(self, a, n: int) -> None:
        """Inclusive scan of the int32 device array a[:n], in place."""
        items = 1 if MAX_BLOCKS is None else max(1, -(-n // (BLOCK * MAX_BLOCKS)))
        nb = max(1, -(-n // (BLOCK * items)))
        key = ("scan", nb)
        if key not in self._d:
            self._d[key] = cuda.device_array(nb, dtype=np.int32)
        sums = self._d[key]
        k_scan_tiles[nb, BLOCK](a, n, items, sums)
        if nb > 1:
            self._scan(sums, nb)
            k_add_tile_offsets[nb, BLOCK](a, n, items, sums)

    def _sort(self) -> None:
        """The counting sort by cell of neighbours.sort_by_cell, on the device (module docstring)."""
        self._ensure_device()
        self._device_newer = True
        d, g = self._d, self.grid
        n = self._host.n_total
        nkeys = 2 * g.ncells
        cs = d["cell_start"]
        k_fill[blocks(nkeys + 2), BLOCK](nkeys + 2, cs, 0)
        k_assign_cells[blocks(n), BLOCK](n, *g.in_grid_order((d["x"], d["y"], d["z"])), d["kind"], *g.lo_grid,
                                         1.0 / g.cell_size, g.n0, g.n1, g.n2, d["cell"], cs, d["gone"])
        self._scan(cs, nkeys + 2)
        self._scan(d["gone"], n)
        k_copy[blocks(nkeys), BLOCK](nkeys, cs, d["cursor"])
        k_scatter[blocks(n), BLOCK](n, d["cell"], nkeys, cs, d["gone"], d["cursor"], d["order"])
        k_stabilise[blocks(nkeys), BLOCK](nkeys, cs, d["order"])
        spare = {np.dtype(np.float64): "spare_f8", np.dtype(np.int8): "spare_i1", np.dtype(np.int32): "spare_i4"}
        for name in ParticleState.CARRIED + ("cell",):
            a = d[name]
            target = spare[a.dtype]
            k_gather[blocks(n), BLOCK](n, a, d["order"], d[target])
            d[name], d[target] = d[target], a
        k_sort_figures[1, 1](cs, g.ncells, d["figures"])
        self._n_moving, self._n_active = (int(v) for v in d["figures"].copy_to_host())
        walls = self._n_active - self._n_moving
        if walls != self._near_walls_count:  # the first sort (a scene never adds walls later)
            near = neighbours.cells_near_walls(cs.copy_to_host(), g.n0, g.n1, g.n2, g.reach)
            d["near_walls"] = cuda.to_device(near)
            self._near_walls_count = walls
        self.slabs = None  # the symmetric loop's plan: not used here

    def _rates(self, for_time_step: bool = False) -> None:
        """Both evaluations compute the per-particle ``visc_rate`` that :meth:`_time_step` reduces,
        so ``for_time_step`` (:meth:`Simulation._rates`) changes nothing here."""
        self._ensure_device()
        self._device_newer = True
        d, g, f, n = self._d, self.grid, self.fluid, self.numerics
        na, nm = self._n_active, self._n_moving
        k_pressure[blocks(na), BLOCK](na, d["rho"], f.rho0, f.tait_b, f.gamma, f.sound_speed, d["p_over_rho2"],
                                      d["sound"])
        xsph = g.in_grid_order(tuple(d[k] for k in XSPH_ARRAYS)) if self.xsph else (None, None, None)
        k_rates[blocks(na), BLOCK](
            nm, na, *g.in_grid_order((d["x"], d["y"], d["z"])), *g.in_grid_order((d["vx"], d["vy"], d["vz"])),
            d["rho"], d["mass"], d["kind"], d["p_over_rho2"], d["sound"], d["cell"], d["cell_start"], d["near_walls"],
            (g.n0, g.n1, g.n2, g.reach), self.h, self.sigma, n.alpha, tuple(self.gravity_grid),
            *g.in_grid_order((d["ax"], d["ay"], d["az"])), d["drho"], d["visc_rate"],
            self.inv_w_dp if self.tensile else None, self.xsph_eps, *xsph, d["counts"])
        k_sum_into[blocks(na), BLOCK](na, d["counts"], d["counters"], PAIRS)

    def _state_args(self):
        d = self._d
        return tuple(d[k] for k in ("x", "y", "z", "vx", "vy", "vz", "rho", "x_n", "y_n", "z_n", "vx_n", "vy_n",
                                    "vz_n", "rho_n"))

    def _xsph_world(self):
        return tuple(self._d[k] for k in XSPH_ARRAYS) if self.xsph else (None, None, None)

    def _remove_lost_fluid(self) -> None:
        self._ensure_device()
        self._device_newer = True
        d, lo, hi = self._d, self.grid.lo, self.grid.hi
        n = self._n_active
        k_remove_lost[blocks(n), BLOCK](n, d["kind"], d["x"], d["y"], d["z"], d["vx"], d["vy"], d["vz"],
                                        lo[0], lo[1], lo[2], hi[0], hi[1], hi[2], d["rho"], self.rho_min,
                                        self.rho_max, d["counters"])

    def _read_counters(self) -> None:
        c = self._d["counters"].copy_to_host()
        self.pair_interactions += int(c[PAIRS])
        self.lost_left_domain += int(c[LEFT])
        self.lost_bad_density += int(c[BAD])
        self._d["counters"].copy_to_device(np.zeros(3, dtype=np.int64))

    def _count_fluid(self, n: int) -> int:
        out = self._d["fluid"]
        out.copy_to_device(np.zeros(1, dtype=np.int64))
        k_count_kind[blocks(n), BLOCK](n, self._d["kind"], FLUID, out)
        return int(out.copy_to_host()[0])

    def _time_step(self, n: int) -> float:
        limits = self._d["limits"]
        limits.copy_to_device(np.full(2, math.inf))
        d = self._d
        k_time_step[blocks(n), BLOCK](n, d["kind"], d["ax"], d["ay"], d["az"], d["sound"], d["visc_rate"], self.h,
                                      limits)
        force, acoustic = limits.copy_to_host()
        return self.numerics.courant * min(float(force), float(acoustic))

    def step(self) -> float:
        """Advance one time step on the device; returns dt [s] (as Simulation.step)."""
        t0 = _time.perf_counter()
        self._remove_lost_fluid()
        self._sort()
        n = self._n_active
        if n == 0 or (not self.post_step and self._count_fluid(n) == 0):
            self._read_counters()
            raise NumericalFailure("no fluid particles left in the domain")
        self.particle_steps += n
        state = self._state_args()
        k_save[blocks(n), BLOCK](n, *state)
        self._rates()
        dt = self._time_step(n)
        if not (dt > 0.0 and math.isfinite(dt)):
            if dt == math.inf:  # no fluid forces at all (e.g. only walls and buffer so far)
                dt = self.numerics.courant * self.h / self.fluid.sound_speed
            else:
                self._read_counters()
                raise NumericalFailure(f"time step is {dt!r} at t = {self.time:.6g} s (step {self.steps})")
        half = 0.5 * dt
        d = self._d
        rates = (d["ax"], d["ay"], d["az"], d["drho"])
        k_predict[blocks(n), BLOCK](n, d["kind"], half, *state, *rates, self.rho_floor, *self._xsph_world())
        self._rates()
        k_correct[blocks(n), BLOCK](n, d["kind"], half, *state, *rates, self.rho_floor, *self._xsph_world())
        self._remove_lost_fluid()
        self.steps += 1
        every = self.numerics.shepard_every
        if every and self.steps % every == 0:
            self.apply_shepard_filter()
        self._read_counters()
        self.time += dt
        self.last_dt = dt
        if self.post_step:
            self._run_hooks(dt)
        self.wall_seconds += _time.perf_counter() - t0
        return dt

    def _run_hooks(self, dt: float) -> None:
        """The post-step hooks, in order (module docstring).

        The open boundaries of sphflow.sph.open_boundaries run on the device (their kernels call
        the CPU hooks' per-particle bodies; their host bookkeeping is the hooks' own methods);
        any other hook runs on the host and gets the host state when it reads ``sim.state``.
        """
        for hook in self.post_step:
            on_device = DEVICE_HOOKS.get(type(hook))
            if on_device is None:
                hook(self, dt)
            else:
                on_device(self, hook, dt)

    def _hook_count(self, launch) -> int:
        """Zero the device's hook counter, ``launch(counter)``, and read the counter back."""
        out = self._d["hook_count"]
        k_fill[1, 1](1, out, 0)
        launch(out)
        return int(out.copy_to_host()[0])

    def _outflow_on_device(self, hook: PlaneOutflow, dt: float) -> None:
        """PlaneOutflow.__call__ on the device arrays."""
        self._ensure_device()
        self._device_newer = True
        d, p, q = self._d, hook.point, hook.normal
        n = self._n_active
        hook.left_outflow += self._hook_count(lambda out: k_outflow[blocks(n), BLOCK](
            n, d["kind"], d["x"], d["y"], d["z"], d["vx"], d["vy"], d["vz"], p[0], p[1], p[2], q[0], q[1], q[2],
            out))

    def _inflow_on_device(self, hook: BufferInflow, dt: float) -> None:
        """BufferInflow.__call__ on the device arrays: the release of buffer past x_in, then the
        new slices (hook.advance says which) in the first GONE slots, as on the CPU."""
        self._ensure_device()
        self._device_newer = True
        d = self._d
        n = self._host.n_total  # as on the CPU: slots filled since the last sort lie past n_active
        hook.entered += self._hook_count(lambda out: k_release[blocks(n), BLOCK](n, d["kind"], d["x"], hook.x_in,
                                                                                 out))
        new_slices = hook.advance(dt)
        if not new_slices:
            return
        k = len(hook.template_yz)
        rank = d["gone"]  # the sort's scratch: the next sort fills it afresh
        k_gone_flags[blocks(n), BLOCK](n, d["kind"], rank)
        self._scan(rank, n)
        free = int(rank[n - 1:n].copy_to_host()[0])
        hook.check_pool(self, free, len(new_slices))
        z_values = np.concatenate([hook.slice_z(x_slice) for x_slice in new_slices])  # the CPU's arithmetic
        x_slices = np.array(new_slices, dtype=np.float64)
        k_place_slices[blocks(n), BLOCK](
            n, d["kind"], rank, k, k * len(new_slices), cuda.to_device(x_slices),
            cuda.to_device(np.ascontiguousarray(hook.template_yz[:, 0])), cuda.to_device(z_values),
            cuda.to_device(hook.template_rho), hook.velocity, -hook.slope * hook.velocity, hook.particle_mass,
            d["x"], d["y"], d["z"], d["vx"], d["vy"], d["vz"], d["rho"], d["mass"])

    def apply_shepard_filter(self, reuse_list: bool = False) -> None:
        """Shepard-filtered fluid densities (the paper's Eqs. 6-7), on the device: the gather
        form, so ``reuse_list`` (Simulation's pair list, which the device has none of) changes
        nothing; it is taken so that the method is called as Simulation's is."""
        self._ensure_device()
        self._device_newer = True
        d, g = self._d, self.grid
        n = self._n_active
        k_shepard[blocks(n), BLOCK](n, *g.in_grid_order((d["x"], d["y"], d["z"])), d["rho"], d["mass"], d["kind"],
                                    d["cell"], d["cell_start"], (g.n0, g.n1, g.n2, g.reach), self.h, self.sigma,
                                    d["spare_f8"])
        k_copy[blocks(n), BLOCK](n, d["spare_f8"], d["rho"])


#: Post-step hooks with a device implementation (exact types: a subclass may do more on the host).
DEVICE_HOOKS = {PlaneOutflow: CudaSimulation._outflow_on_device, BufferInflow: CudaSimulation._inflow_on_device}
