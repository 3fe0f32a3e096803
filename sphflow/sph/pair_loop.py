"""The rates of the paper's Eqs. 2-3 as a symmetric pair loop: each i-j pair is evaluated once.

The equations are those of :mod:`.equations` (continuity, momentum with Monaghan viscosity);
only the loop differs. A pair's kernel gradient, v_ij . r_ij and viscous term are the same
seen from i and from j, so one evaluation updates both (Newton's third law holds pair by
pair):

    drho_i += m_j v_ij.r_ij F_ij        drho_j += m_i v_ij.r_ij F_ij
    a_i    -= m_j PV_ij F_ij r_ij       a_j    += m_i PV_ij F_ij r_ij

with F_ij = (dW/dr)/r and PV_ij = P_i/rho_i^2 + P_j/rho_j^2 + Pi_ij (+ R_ij f_ij^4 with the
tensile correction, also symmetric in i and j). Compared with the gather loop this halves the
candidate checks and the kernel evaluations. The XSPH sum of a fluid-fluid pair is antisymmetric
in the same way (see equations):

    dv_hat_i -= eps m_j W_ij / rho_ij v_ij      dv_hat_j += eps m_i W_ij / rho_ij v_ij

so sum_i m_i (v_hat_i - v_i) = 0 pair by pair: XSPH moves no centre of mass.

Which pairs: only moving particles (fluid and buffer) are destinations. With the cell index
c = c0 + n0 (c1 + n1 c2) (see neighbours), a moving particle i in cell (c0, c1, c2) takes the
moving sources in its *forward half-shell*: the cells at +-reach whose (c2, c1, c0) is
lexicographically after its own, and, in its own cell, the moving particles stored after it;
and the wall sources in its whole block of cells at +-reach. Wall-wall pairs do nothing
(walls neither move nor see each other). Every pair within 2h is then taken exactly once, and
walls cost nothing as destinations: they are half the particles of the bench scene, and their
loop took 13-19% of the pair loop's time, most of it finding empty rows (docs/performance.md).

Where the sources come from: the step's pair list (:mod:`.pair_list`), which scans those cells
once per step, at t^n, and keeps the candidates within 2h plus the most any pair can close in
before the corrector's evaluation. Both evaluations of a step run over it; they find the pairs
a scan of the cells would, in its order, so the sums are the same bit for bit, and the scan's
candidate tests (about 100 per destination for about 15 sources) are made once instead of
twice, without a branch.

Races: a destination in layer c2 writes to moving sources in layers c2..c2+reach and to walls
in layers c2-reach..c2+reach. The layers are grouped into slabs at least 2 reach thick; even
slabs run in parallel first, then odd slabs, so no two threads ever write the same particle
(two slabs of one colour are separated by a whole slab of the other, 2 reach layers or more,
and each writes at most reach layers beyond its own).

Balance: numba splits a prange's iterations into one contiguous block per thread, whatever
``numba.parallel_chunksize`` asks (measured with numba 0.68 on the omp and workqueue layers:
docs/performance.md). So the loop runs over workers, not slabs: :func:`assign_slabs` hands each
thread its own list of slabs of one colour, the largest first to the least loaded (LPT), by
the work each slab did in the previous evaluation (:func:`layer_work`: its pairs, counted per
layer by the loop itself, and a scan cost per moving particle).

Kinds: buffer particles act on others but take no rates (their motion is prescribed), walls
take only the continuity rate; both are enforced by :func:`finish_rates`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .equations import (ETA2_COEF, larger, monaghan_viscosity, tensile_coefficient, tensile_term,
                        xsph_factor)
from .kernels import grad_factor, kernel_value, separation
from .state import BUFFER, FLUID, WALL

#: The weight of a moving destination in the slab plan, in pair contributions, beside the
#: contributions the layer had (:func:`layer_work`). Chosen when each evaluation scanned the
#: cells, from an estimate that the scan was a sixth of the loop; replaying the step's pair list
#: instead showed the scan to be nearer three fifths (docs/performance.md, 2026-12-18 night). The
#: scan now runs once per step in a parallel region of its own under the same plan, and weights
#: of 3, 8, 15 and 30 gave steps within the machine's spread of each other there, so 3 stays.
SCAN_COST_IN_PAIRS = 3.0


def layer_work(cell_start: np.ndarray, layer_cells: int, n_layers: int, layer_pairs=None) -> np.ndarray:
    """Estimated cost of each cell layer as a destination, in pairs.

    ``layer_pairs`` are the pairs the loop found per destination layer in its last evaluation
    (:func:`symmetric_rates`); the flow moves less than a cell per step, so they predict the
    next evaluation's well. Each moving particle adds its scan (SCAN_COST_IN_PAIRS). Without
    counts (the first step), the moving particles alone.
    """
    pairs = np.zeros(n_layers, dtype=np.int64) if layer_pairs is None else np.asarray(layer_pairs)
    return _layer_work(cell_start, layer_cells, n_layers, pairs)


@njit(cache=True)
def _layer_work(cell_start, layer_cells, n_layers, layer_pairs):
    work = np.empty(n_layers)
    for layer in range(n_layers):
        moving = cell_start[(layer + 1) * layer_cells] - cell_start[layer * layer_cells]
        work[layer] = SCAN_COST_IN_PAIRS * moving + layer_pairs[layer]
    return work


@njit(cache=True)
def _slab_cut(n_layers, reach, n_threads):
    """(thickness, number) of the slabs: at least 2 reach layers thick (the race argument in the
    module docstring), about 4 per thread per colour, so that the schedule has pieces to balance."""
    thickness = 2 * max(reach, 1)
    return thickness, max(1, min(n_layers // thickness, 8 * n_threads))


def plan_slabs(cell_start: np.ndarray, layer_cells: int, n_layers: int, reach: int, n_threads: int,
               work: np.ndarray | None = None) -> np.ndarray:
    """Slab boundaries (layer indices, first 0, last n_layers) of about equal work.

    Each slab is at least 2 ``reach`` layers thick (the race argument in the module docstring);
    aims at 4 slabs per thread per colour, so that :func:`assign_slabs` has pieces to balance.
    ``work`` is the cost of each layer (:func:`layer_work`; default: its moving particles, as
    walls are no destinations and a wall far from water costs nothing).
    """
    if work is None:
        work = layer_work(cell_start, layer_cells, n_layers)
    return slab_edges_by_work(np.cumsum(np.asarray(work, dtype=np.float64)), n_layers,
                              *_slab_cut(n_layers, reach, n_threads))


@njit(cache=True)
def slab_edges_by_work(cumulative_work, n_layers, thickness, n_slabs):
    """:func:`plan_slabs`'s cut (compiled: it runs every step, over every layer): a slab ends
    after the first layer at least ``thickness`` layers into it where the cumulative work
    reaches its share, k / n_slabs of the total for the k-th edge."""
    total = cumulative_work[-1] if n_layers else 0.0
    # at most n_slabs + 1 cuts when there is work, one every `thickness` layers when there is none
    edges = np.empty(max(n_slabs, n_layers) + 3, dtype=np.int64)
    edges[0] = 0
    count = 1
    for layer in range(n_layers):
        thick_enough = layer + 1 - edges[count - 1] >= thickness
        if thick_enough and cumulative_work[layer] >= total * count / n_slabs and layer + 1 < n_layers:
            edges[count] = layer + 1
            count += 1
    if n_layers - edges[count - 1] < thickness and count > 1:
        count -= 1  # the last slab would be too thin: merge it into the one before
    edges[count] = n_layers
    return edges[: count + 1].copy()


def assign_slabs(edges: np.ndarray, work: np.ndarray, n_threads: int) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """Each thread's slabs, per colour: ((worker_start, slab_order) of colour 0, of colour 1).

    Worker w takes the slabs ``slab_order[worker_start[w]:worker_start[w + 1]]``. Longest
    processing time first: the slabs of a colour, largest ``work`` (per layer, summed over the
    slab) first, each to the worker with the least work so far, which leaves the threads at most
    one slab apart.
    """
    n_workers = max(1, int(n_threads))
    slab_work = _slab_work(np.asarray(edges, dtype=np.int64), np.asarray(work, dtype=np.float64))
    return tuple(colour_schedule(slab_work, colour, n_workers) for colour in (0, 1))


@njit(cache=True)
def _slab_work(edges, work):
    cumulative = np.zeros(work.shape[0] + 1)
    cumulative[1:] = np.cumsum(work)
    return cumulative[edges[1:]] - cumulative[edges[:-1]]


@njit(cache=True)
def plan_step(cell_start, layer_cells, n_layers, layer_pairs, reach, n_threads):
    """The step's whole plan in one compiled call: :func:`layer_work`, :func:`plan_slabs` and
    :func:`assign_slabs` in turn, the same edges and schedules. One call, because between the
    step's parallel regions each small call costs several times its isolated time (the three
    took 27-36 us after a parallel region against 8-12 us for this one, on the 7 mm bend).
    Returns (edges, worker_start and slab_order of colour 0, of colour 1)."""
    work = _layer_work(cell_start, layer_cells, n_layers, layer_pairs)
    thickness, n_slabs = _slab_cut(n_layers, reach, n_threads)
    edges = slab_edges_by_work(np.cumsum(work), n_layers, thickness, n_slabs)
    slab_work = _slab_work(edges, work)
    n_workers = max(1, n_threads)
    start0, order0 = colour_schedule(slab_work, 0, n_workers)
    start1, order1 = colour_schedule(slab_work, 1, n_workers)
    return edges, start0, order0, start1, order1


@njit(cache=True)
def colour_schedule(slab_work, colour, n_workers):
    """(worker_start, slab_order) of one colour's slabs by LPT (:func:`assign_slabs`; compiled:
    it runs every step). Ties go to the earlier slab and the lower worker, as stable sorts and
    argmin give them."""
    slabs = np.arange(colour, slab_work.shape[0], 2)
    loads = np.zeros(n_workers)
    owner = np.empty(slabs.shape[0], dtype=np.int64)
    for k in np.argsort(-slab_work[slabs], kind="mergesort"):
        w = np.argmin(loads)
        owner[k] = w
        loads[w] += slab_work[slabs[k]]
    by_worker = np.argsort(owner, kind="mergesort")
    starts = np.searchsorted(owner[by_worker], np.arange(n_workers + 1)).astype(np.int64)
    return starts, slabs[by_worker].astype(np.int64)


@njit(parallel=True, fastmath=True, error_model="numpy", cache=True)
def symmetric_rates(
    slab_edges, worker_start, slab_order, x, y, z, vx, vy, vz, rho, mass, kind, p_over_rho2, sound,
    cell_start, layer_cells, slab_first, sources, ends, h, sigma, alpha, ax, ay, az, drho, signal_speed,
    layer_pairs, inv_w_dp, xsph_eps, xsph_dvx, xsph_dvy, xsph_dvz,
):
    """Accumulate the pair sums of the slabs of one colour, as :func:`assign_slabs` shares them
    out: worker w takes slabs ``slab_order[worker_start[w]:worker_start[w + 1]]``.

    Each destination's sources are those the step's pair list holds for it (:mod:`.pair_list`:
    ``sources[ends[i - 1]:ends[i]]``, from ``slab_first[slab]`` for a slab's first
    destination), built over the same slab plan; the pairs within 2h of them are evaluated.
    ``layer_cells`` is n0 n1, the cells of one layer.

    The accumulators must be zeroed before colour 0 (:func:`clear_rates`, and xsph_dv* with
    :func:`clear_xsph` when given), and so must ``layer_pairs`` (int64, one per cell layer),
    where each destination adds its count of contributions to its own layer's. Coordinates are
    in the grid's axis order. The options ``inv_w_dp``, ``xsph_eps`` and xsph_dv* are those of
    :func:`.equations.fluid_rates` (None = off, compiled out); XSPH takes fluid-fluid pairs only. ``alpha`` None is alpha = 0
    compiled out: the viscous term's division is then saved on every pair (the calibration runs
    have alpha = 0), and the sums are the same bit for bit.

    ``signal_speed`` (float64, one per worker, or None when no time step is taken from this
    evaluation, as in the corrector's) gathers the time step's signal speed: worker w raises
    ``signal_speed[w]`` to the largest c_k + |mu_kj| over its pairs with a fluid end k, where
    mu_kj = h v_kj.r_kj / (r_kj^2 + eta^2) (see :func:`.integrator.time_step`); a fluid-fluid
    pair counts for the end of larger c. It replaces the gather loop's per-particle
    ``visc_rate``, so that no pair writes a maximum to its source, and with None the corrector's
    evaluation computes no mu at all. The largest c_k + max_j |mu_kj| over fluid k is the same
    number, bit for bit, whichever way it is gathered (rounded sums are monotonic).

    Returns the number of ordered i-j
    contributions within the support (a fluid-fluid pair counts 2, fluid-wall 2, fluid-buffer
    and wall-buffer 1), the count a gather loop over the same pairs makes.

    The source index is unsigned, so that numba adds no wrap-around for negative indices to
    each of the dozen array reads and writes of a pair.
    """
    inv_h = 1.0 / h
    support2 = 4.0 * h * h
    eta2 = ETA2_COEF * h * h
    tiny2 = 1e-12 * h * h
    n_pairs = 0
    for worker in prange(worker_start.shape[0] - 1):
        count = 0
        signal = signal_speed[worker] if signal_speed is not None else 0.0
        for q in range(worker_start[worker], worker_start[worker + 1]):
            slab = slab_order[q]
            listed = slab_first[slab]
            for layer in range(slab_edges[slab], slab_edges[slab + 1]):
                count_before_layer = count
                for i in range(cell_start[layer * layer_cells], cell_start[(layer + 1) * layer_cells]):
                    x_i, y_i, z_i = x[i], y[i], z[i]
                    vx_i, vy_i, vz_i = vx[i], vy[i], vz[i]
                    rho_i, p_i, c_i, m_i = rho[i], p_over_rho2[i], sound[i], mass[i]
                    r_i = tensile_coefficient(p_i)
                    buffer_i = kind[i] == BUFFER
                    fluid_i = kind[i] == FLUID
                    signal_c_i = c_i if fluid_i else -1.0  # sound speeds are positive: -1 marks "not fluid"
                    ax_i = 0.0
                    ay_i = 0.0
                    az_i = 0.0
                    drho_i = 0.0
                    xsph_x_i = 0.0
                    xsph_y_i = 0.0
                    xsph_z_i = 0.0
                    last = ends[i]
                    for k in range(listed, last):
                        j = np.uint64(sources[k])
                        dx, dy, dz, r2 = separation(x_i, y_i, z_i, x, y, z, j)
                        if r2 >= support2 or r2 < tiny2:
                            continue
                        buffer_j = kind[j] == BUFFER
                        if buffer_i and buffer_j:
                            continue
                        count += 2 - int(buffer_i) - int(buffer_j)
                        r = math.sqrt(r2)
                        f = grad_factor(r, inv_h, sigma)
                        dvx = vx_i - vx[j]
                        dvy = vy_i - vy[j]
                        dvz = vz_i - vz[j]
                        v_dot_r = dvx * dx + dvy * dy + dvz * dz
                        pressure_viscous = p_i + p_over_rho2[j]
                        if alpha is not None:  # artificial viscosity
                            mu = h * v_dot_r / (r2 + eta2)
                            pressure_viscous += monaghan_viscosity(alpha, c_i, sound[j], rho_i, rho[j], mu)
                        m_j = mass[j]
                        if inv_w_dp is not None:  # tensile correction
                            pressure_viscous += tensile_term(
                                kernel_value(r, inv_h, sigma), inv_w_dp, r_i,
                                tensile_coefficient(p_over_rho2[j]))
                        if xsph_dvx is not None and fluid_i and kind[j] == FLUID:
                            w = kernel_value(r, inv_h, sigma)
                            s_xsph_i = xsph_factor(xsph_eps, m_j, w, rho_i, rho[j])
                            xsph_x_i -= s_xsph_i * dvx
                            xsph_y_i -= s_xsph_i * dvy
                            xsph_z_i -= s_xsph_i * dvz
                            s_xsph_j = xsph_factor(xsph_eps, m_i, w, rho_i, rho[j])
                            xsph_dvx[j] += s_xsph_j * dvx
                            xsph_dvy[j] += s_xsph_j * dvy
                            xsph_dvz[j] += s_xsph_j * dvz
                        s_j = m_i * pressure_viscous * f
                        ax[j] += s_j * dx
                        ay[j] += s_j * dy
                        az[j] += s_j * dz
                        drho[j] += m_i * v_dot_r * f
                        drho_i += m_j * v_dot_r * f
                        s_i = m_j * pressure_viscous * f
                        ax_i -= s_i * dx
                        ay_i -= s_i * dy
                        az_i -= s_i * dz
                        if signal_speed is not None:
                            c_k = larger(signal_c_i, sound[j] if kind[j] == FLUID else -1.0)
                            signal_k = c_k + abs(h * v_dot_r) / (r2 + eta2)
                            signal = signal_k if (c_k > 0.0 and signal_k > signal) else signal
                    listed = last
                    ax[i] += ax_i
                    ay[i] += ay_i
                    az[i] += az_i
                    drho[i] += drho_i
                    if xsph_dvx is not None and fluid_i:
                        xsph_dvx[i] += xsph_x_i
                        xsph_dvy[i] += xsph_y_i
                        xsph_dvz[i] += xsph_z_i
                layer_pairs[layer] += count - count_before_layer
        n_pairs += count
        if signal_speed is not None:
            signal_speed[worker] = signal
    return n_pairs


@njit(parallel=True, cache=True)
def clear_rates(n, ax, ay, az, drho):
    """Zero the accumulators of the first n particles."""
    for i in prange(n):
        ax[i] = 0.0
        ay[i] = 0.0
        az[i] = 0.0
        drho[i] = 0.0


@njit(parallel=True, cache=True)
def clear_xsph(n, xsph_dvx, xsph_dvy, xsph_dvz):
    """Zero the XSPH accumulators of the first n particles."""
    for i in prange(n):
        xsph_dvx[i] = 0.0
        xsph_dvy[i] = 0.0
        xsph_dvz[i] = 0.0


@njit(parallel=True, cache=True)
def finish_rates(n, kind, ax, ay, az, drho, g0, g1, g2):
    """Add the body force to fluid; zero what buffer particles and walls must not take.

    (g0, g1, g2) is the gravity acceleration in the grid's axis order [m/s^2].
    """
    for i in prange(n):
        k = kind[i]
        if k == FLUID:
            ax[i] += g0
            ay[i] += g1
            az[i] += g2
        elif k == WALL:
            ax[i] = 0.0
            ay[i] = 0.0
            az[i] = 0.0
        else:
            ax[i] = 0.0
            ay[i] = 0.0
            az[i] = 0.0
            drho[i] = 0.0
