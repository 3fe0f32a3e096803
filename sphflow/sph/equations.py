"""The SPH equations of seed section 1, as gather loops over the sorted cell list.

For each destination particle i, the sum runs over sources j within 2h:

continuity (seed Eq. 2a)   D rho_i / Dt = sum_j m_j v_ij . grad_i W_ij
momentum   (seed Eq. 2b)   D v_i / Dt   = - sum_j m_j (P_j/rho_j^2 + P_i/rho_i^2 + Pi_ij) grad_i W_ij + g
artificial viscosity (Eq. 3, Monaghan 1992)
                           Pi_ij = - alpha c_ij mu_ij / rho_ij  if v_ij . r_ij < 0, else 0,
                           mu_ij = h v_ij . r_ij / (r_ij^2 + 0.01 h^2),
                           c_ij = (c_i + c_j)/2, rho_ij = (rho_i + rho_j)/2,

with v_ij = v_i - v_j and r_ij = r_i - r_j. Wall particles (dynamic boundary particles)
take the continuity sum only (:func:`wall_continuity`); buffer particles take no sum (nothing
acts on them) but act as sources on everyone else. Each i is written by one thread only, so
the loops are race-free. The cell sort (see neighbours) puts the moving particles (fluid and
buffer, mixed in cell order) before the walls, and gone particles last, so each function runs
over one contiguous block. Coordinates, velocities, rates, cell counts and the gravity vector
(g_x, g_y, g_z) [m/s^2] are passed in the grid's axis order (neighbours.CellGrid.axes).

These gather loops are the reference form; the time step uses the symmetric pair loop of
pair_loop by default, which evaluates each pair once and is tested against them.

Shepard filter (seed Eqs. 6-7): rho_i = sum_j m_j W_ij / sum_j (m_j/rho_j) W_ij, self included.
"""

from __future__ import annotations

import math

from numba import njit, prange

from .kernels import grad_factor, kernel_value
from .state import FLUID, GONE

#: eta^2 = 0.01 h^2 keeps mu_ij finite when two particles nearly coincide (seed Eq. 3).
ETA2_COEF = 0.01


# The two helpers below are written as selects, not branches: in a disordered flow the sign of
# v_ij . r_ij and which of two rates is larger change unpredictably from pair to pair, and a
# mispredicted branch in the pair loop costs more than evaluating both sides. Symmetric pair
# loop, 2 threads, ns per particle-step, old and new code alternating: 452-563 -> 367-461 on the
# 4.5 mm pipe bend (from t = 0.14 s), 393-515 -> 353-375 on the benchmark scene after 0.5 s;
# `sphflow bench` (0.2 s, flow still nearly on its lattice) 3.17-3.22M -> 3.42-3.57M particle-steps/s.


@njit(cache=True, inline="always")
def monaghan_viscosity(alpha, c_i, c_j, rho_i, rho_j, mu):
    """Pi_ij of seed Eq. 3: -alpha c_ij mu_ij / rho_ij for approaching pairs (mu_ij < 0), else 0.

    c_ij and rho_ij are the means of i and j; their factors 1/2 cancel.
    """
    mu_approaching = mu if mu < 0.0 else 0.0
    return -alpha * (c_i + c_j) * mu_approaching / (rho_i + rho_j)


@njit(cache=True, inline="always")
def larger(a, b):
    """max(a, b) for the viscous time-step rate, as a select."""
    return a if a > b else b


@njit(cache=True, inline="always")
def _search_box(key, ncx, ncy, ncz, reach):
    """First and last cell index along x, y and z of the block around a particle's cell."""
    c = key % (ncx * ncy * ncz)  # walls carry an offset of ncells in their key, see neighbours
    t = c // ncx
    cx, cy, cz = c - t * ncx, t % ncy, t // ncy
    return (max(cx - reach, 0), min(cx + reach, ncx - 1), max(cy - reach, 0), min(cy + reach, ncy - 1),
            max(cz - reach, 0), min(cz + reach, ncz - 1))


@njit(parallel=True, fastmath=True, cache=True)
def fluid_rates(
    first, last, x, y, z, vx, vy, vz, rho, mass, kind, p_over_rho2, sound,
    cell, cell_start, near_walls, ncx, ncy, ncz, reach, h, sigma, alpha, g_x, g_y, g_z,
    ax, ay, az, drho, visc_rate,
):
    """Continuity, momentum and artificial viscosity (seed Eqs. 2-3) for fluid i in first..last-1.

    Sources are moving particles (fluid, buffer) and walls. Buffer particles in the range get
    zero rates: their motion is prescribed. Returns the number of i-j evaluations within the
    support.
    """
    inv_h = 1.0 / h
    support2 = 4.0 * h * h
    eta2 = ETA2_COEF * h * h
    tiny2 = 1e-12 * h * h
    ncells = ncx * ncy * ncz
    n_pairs = 0
    for i in prange(first, last):
        if kind[i] != FLUID:
            ax[i] = 0.0
            ay[i] = 0.0
            az[i] = 0.0
            drho[i] = 0.0
            visc_rate[i] = 0.0
            continue
        x_i, y_i, z_i = x[i], y[i], z[i]
        vx_i, vy_i, vz_i = vx[i], vy[i], vz[i]
        rho_i, p_i, c_i = rho[i], p_over_rho2[i], sound[i]
        ax_i = 0.0
        ay_i = 0.0
        az_i = 0.0
        drho_i = 0.0
        visc_i = 0.0
        count_i = 0
        x_first, x_last, y_first, y_last, z_first, z_last = _search_box(cell[i], ncx, ncy, ncz, reach)
        # moving ranges, then wall ranges if a wall is near (see neighbours.cells_near_walls)
        n_sources = 2 if near_walls[cell[i]] else 1
        for source in range(n_sources):
            offset = source * ncells
            for zc in range(z_first, z_last + 1):
                for yc in range(y_first, y_last + 1):
                    row = offset + (zc * ncy + yc) * ncx
                    for j in range(cell_start[row + x_first], cell_start[row + x_last + 1]):
                        dx = x_i - x[j]
                        dy = y_i - y[j]
                        dz = z_i - z[j]
                        r2 = dx * dx + dy * dy + dz * dz
                        if r2 >= support2 or r2 < tiny2:
                            continue
                        count_i += 1
                        f = grad_factor(math.sqrt(r2), inv_h, sigma)
                        dvx = vx_i - vx[j]
                        dvy = vy_i - vy[j]
                        dvz = vz_i - vz[j]
                        v_dot_r = dvx * dx + dvy * dy + dvz * dz
                        m_j = mass[j]
                        drho_i += m_j * v_dot_r * f
                        mu = h * v_dot_r / (r2 + eta2)
                        visc_i = larger(visc_i, abs(mu))
                        pressure_viscous = p_i + p_over_rho2[j] + monaghan_viscosity(
                            alpha, c_i, sound[j], rho_i, rho[j], mu)
                        s = -m_j * pressure_viscous * f
                        ax_i += s * dx
                        ay_i += s * dy
                        az_i += s * dz
        ax[i] = ax_i + g_x
        ay[i] = ay_i + g_y
        az[i] = az_i + g_z
        drho[i] = drho_i
        visc_rate[i] = visc_i
        n_pairs += count_i
    return n_pairs


@njit(parallel=True, fastmath=True, cache=True)
def wall_continuity(
    first, last, x, y, z, vx, vy, vz, mass, cell, cell_start, ncx, ncy, ncz, reach, h, sigma, drho,
):
    """Continuity (seed Eq. 2a) for dynamic boundary particles first..last-1.

    Walls are at rest, so only moving sources (fluid, buffer) contribute. Returns the number of
    i-j evaluations within the support.
    """
    inv_h = 1.0 / h
    support2 = 4.0 * h * h
    n_pairs = 0
    for i in prange(first, last):
        x_i, y_i, z_i = x[i], y[i], z[i]
        drho_i = 0.0
        count_i = 0
        x_first, x_last, y_first, y_last, z_first, z_last = _search_box(cell[i], ncx, ncy, ncz, reach)
        for zc in range(z_first, z_last + 1):
            for yc in range(y_first, y_last + 1):
                row = (zc * ncy + yc) * ncx
                for j in range(cell_start[row + x_first], cell_start[row + x_last + 1]):
                    dx = x_i - x[j]
                    dy = y_i - y[j]
                    dz = z_i - z[j]
                    r2 = dx * dx + dy * dy + dz * dz
                    if r2 >= support2:
                        continue
                    count_i += 1
                    f = grad_factor(math.sqrt(r2), inv_h, sigma)
                    drho_i -= mass[j] * (vx[j] * dx + vy[j] * dy + vz[j] * dz) * f
        drho[i] = drho_i
        n_pairs += count_i
    return n_pairs


@njit(parallel=True, fastmath=True, cache=True)
def shepard_density(
    n_active, x, y, z, rho, mass, kind, cell, cell_start, ncx, ncy, ncz, reach, h, sigma, rho_new
):
    """Shepard-filtered density (seed Eqs. 6-7) of fluid particles into rho_new.

    Sources are fluid and buffer particles. Walls are left out because their density is not
    a fluid state (it rises to repel); mixing it in would pull near-wall fluid towards it.
    The kernel deficiency near walls and the free surface cancels in the ratio.
    """
    inv_h = 1.0 / h
    support2 = 4.0 * h * h
    w_self = kernel_value(0.0, inv_h, sigma)
    for i in prange(n_active):
        if kind[i] != FLUID:
            rho_new[i] = rho[i]
            continue
        x_i, y_i, z_i = x[i], y[i], z[i]
        numerator = mass[i] * w_self
        denominator = mass[i] / rho[i] * w_self
        x_first, x_last, y_first, y_last, z_first, z_last = _search_box(cell[i], ncx, ncy, ncz, reach)
        for zc in range(z_first, z_last + 1):
            for yc in range(y_first, y_last + 1):
                row = (zc * ncy + yc) * ncx  # moving ranges only: walls are not sources here
                for j in range(cell_start[row + x_first], cell_start[row + x_last + 1]):
                    if j == i or kind[j] == GONE:  # removed this step, not yet sorted out
                        continue
                    dx = x_i - x[j]
                    dy = y_i - y[j]
                    dz = z_i - z[j]
                    r2 = dx * dx + dy * dy + dz * dz
                    if r2 >= support2:
                        continue
                    w = kernel_value(math.sqrt(r2), inv_h, sigma)
                    numerator += mass[j] * w
                    denominator += mass[j] / rho[j] * w
        rho_new[i] = numerator / denominator
