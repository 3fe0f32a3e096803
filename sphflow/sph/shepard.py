"""The Shepard density filter (the paper's Eqs. 6-7) as a symmetric pair sum over the pair list.

For a fluid particle i,

    rho_i <- sum_j m_j W_ij / sum_j (m_j / rho_j) W_ij,

over i itself and the fluid and buffer particles j within 2h (walls are left out, see
:func:`.equations.shepard_density`, the gather form it is tested against). W_ij is symmetric,
so one evaluation of a pair serves both ends:

    num_i += m_j W_ij    den_i += m_j / rho_j W_ij    num_j += m_i W_ij    den_j += m_i / rho_i W_ij

The pairs are those of a pair list (:mod:`.pair_list`) over the step's cell sort: the
forward half-shell of moving sources, each pair once, under the same slab plan, so that no two
threads write one particle (see :mod:`.pair_loop`, "Races"). The gather form checks every
candidate of the 27 cells around each fluid particle and evaluates the kernel on each of them
(about 200 per particle); this evaluates it on the pairs within 2h, about 16 per particle.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .kernels import kernel_value, separation
from .state import FLUID, GONE, WALL


@njit(parallel=True, fastmath=True, error_model="numpy", cache=True)
def shepard_sums(slab_edges, worker_start, slab_order, x, y, z, rho, mass, kind, cell_start, layer_cells,
                 slab_first, sources, ends, h, sigma, numerator, denominator):
    """Add the pair terms of the slabs of one colour to ``numerator`` and ``denominator``.

    The schedule and the list's layout are those of :func:`.pair_loop.symmetric_rates`;
    coordinates in the grid's axis order. Both accumulators must hold each particle's own term
    (m_i W(0) and m_i / rho_i W(0)) before colour 0. Particles removed since the list was built
    (GONE; their density may be NaN) take no part, as source or destination.
    """
    inv_h = 1.0 / h
    support2 = 4.0 * h * h
    for worker in prange(worker_start.shape[0] - 1):
        for q in range(worker_start[worker], worker_start[worker + 1]):
            slab = slab_order[q]
            listed = slab_first[slab]
            first = cell_start[slab_edges[slab] * layer_cells]
            for i in range(first, cell_start[slab_edges[slab + 1] * layer_cells]):
                last = ends[i]
                if kind[i] == GONE:
                    listed = last
                    continue
                x_i, y_i, z_i = x[i], y[i], z[i]
                m_i = mass[i]
                volume_i = m_i / rho[i]
                numerator_i = 0.0
                denominator_i = 0.0
                for k in range(listed, last):
                    j = np.uint64(sources[k])
                    r2 = separation(x_i, y_i, z_i, x, y, z, j)[3]
                    if r2 >= support2 or kind[j] == WALL or kind[j] == GONE:
                        continue
                    w = kernel_value(np.sqrt(r2), inv_h, sigma)
                    numerator_i += mass[j] * w
                    denominator_i += mass[j] / rho[j] * w
                    numerator[j] += m_i * w
                    denominator[j] += volume_i * w
                listed = last
                numerator[i] += numerator_i
                denominator[i] += denominator_i


@njit(parallel=True, cache=True)
def own_terms(n, rho, mass, w_self, numerator, denominator):
    """Each particle's own term: numerator m_i W(0), denominator m_i / rho_i W(0)."""
    for i in prange(n):
        numerator[i] = mass[i] * w_self
        denominator[i] = mass[i] / rho[i] * w_self


@njit(parallel=True, cache=True)
def filtered_density(n, kind, numerator, denominator, rho):
    """rho_i = numerator_i / denominator_i for fluid particles; the rest keep theirs."""
    for i in prange(n):
        if kind[i] == FLUID:
            rho[i] = numerator[i] / denominator[i]
