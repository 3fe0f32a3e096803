"""The SPH equations of seed section 1, as gather loops over the sorted cell list.

For each destination particle i, the sum runs over sources j within 2h:

continuity (seed Eq. 2a)   D rho_i / Dt = sum_j m_j v_ij . grad_i W_ij
momentum   (seed Eq. 2b)   D v_i / Dt   = - sum_j m_j (P_j/rho_j^2 + P_i/rho_i^2 + Pi_ij) grad_i W_ij + g
artificial viscosity (Eq. 3, Monaghan 1992)
                           Pi_ij = - alpha c_ij mu_ij / rho_ij  if v_ij . r_ij < 0, else 0,
                           mu_ij = h v_ij . r_ij / (r_ij^2 + 0.01 h^2),
                           c_ij = (c_i + c_j)/2, rho_ij = (rho_i + rho_j)/2,

with v_ij = v_i - v_j and r_ij = r_i - r_j. Wall particles (dynamic boundary particles)
take the continuity sum only; buffer particles take no sum (nothing acts on them) but act as
sources on everyone else. Each i is written by one thread only, so the loop is race-free.

Shepard filter (seed Eqs. 6-7): rho_i = sum_j m_j W_ij / sum_j (m_j/rho_j) W_ij, self included.
"""

from __future__ import annotations

import math

from numba import njit, prange

from .kernels import grad_factor, kernel_value
from .state import BUFFER, FLUID, WALL

#: eta^2 = 0.01 h^2 keeps mu_ij finite when two particles nearly coincide (seed Eq. 3).
ETA2_COEF = 0.01


@njit(cache=True, inline="always")
def _cell_coords(c, ncx, ncy):
    t = c // ncx
    return c - t * ncx, t % ncy, t // ncy


@njit(parallel=True, fastmath=True, cache=True)
def continuity_momentum(
    n_active, x, y, z, vx, vy, vz, rho, mass, kind, p_over_rho2, sound,
    cell, cell_start, ncx, ncy, ncz, h, sigma, alpha, gravity,
    ax, ay, az, drho, visc_rate,
):
    """Rates D rho/Dt and D v/Dt of seed Eq. 2 for particles 0..n_active-1.

    Returns the number of i-j evaluations within the support (the pair-interaction count).
    """
    inv_h = 1.0 / h
    support2 = 4.0 * h * h
    eta2 = ETA2_COEF * h * h
    tiny2 = 1e-12 * h * h
    n_pairs = 0
    for i in prange(n_active):
        kind_i = kind[i]
        if kind_i == BUFFER:
            ax[i] = 0.0
            ay[i] = 0.0
            az[i] = 0.0
            drho[i] = 0.0
            visc_rate[i] = 0.0
            continue
        is_fluid = kind_i == FLUID
        x_i, y_i, z_i = x[i], y[i], z[i]
        vx_i, vy_i, vz_i = vx[i], vy[i], vz[i]
        rho_i, p_i, c_i = rho[i], p_over_rho2[i], sound[i]
        ax_i = 0.0
        ay_i = 0.0
        az_i = 0.0
        drho_i = 0.0
        visc_i = 0.0
        count_i = 0
        cx, cy, cz = _cell_coords(cell[i], ncx, ncy)
        x_first = max(cx - 1, 0)
        x_last = min(cx + 1, ncx - 1)
        for zc in range(max(cz - 1, 0), min(cz + 2, ncz)):
            for yc in range(max(cy - 1, 0), min(cy + 2, ncy)):
                row = (zc * ncy + yc) * ncx
                for j in range(cell_start[row + x_first], cell_start[row + x_last + 1]):
                    dx = x_i - x[j]
                    dy = y_i - y[j]
                    dz = z_i - z[j]
                    r2 = dx * dx + dy * dy + dz * dz
                    if r2 >= support2 or r2 < tiny2:
                        continue
                    kind_j = kind[j]
                    if not is_fluid and kind_j == WALL:
                        continue  # wall-wall: both at rest, no contribution
                    count_i += 1
                    r = math.sqrt(r2)
                    f = grad_factor(r, inv_h, sigma)
                    dvx = vx_i - vx[j]
                    dvy = vy_i - vy[j]
                    dvz = vz_i - vz[j]
                    v_dot_r = dvx * dx + dvy * dy + dvz * dz
                    m_j = mass[j]
                    drho_i += m_j * v_dot_r * f
                    if is_fluid:
                        mu = h * v_dot_r / (r2 + eta2)
                        pressure_viscous = p_i + p_over_rho2[j]
                        if v_dot_r < 0.0:
                            pressure_viscous -= alpha * 0.5 * (c_i + sound[j]) * mu / (0.5 * (rho_i + rho[j]))
                        visc_i = max(visc_i, abs(mu))
                        s = -m_j * pressure_viscous * f
                        ax_i += s * dx
                        ay_i += s * dy
                        az_i += s * dz
        drho[i] = drho_i
        if is_fluid:
            ax[i] = ax_i
            ay[i] = ay_i
            az[i] = az_i - gravity
        else:
            ax[i] = 0.0
            ay[i] = 0.0
            az[i] = 0.0
        visc_rate[i] = visc_i
        n_pairs += count_i
    return n_pairs


@njit(parallel=True, fastmath=True, cache=True)
def shepard_density(
    n_active, x, y, z, rho, mass, kind, cell, cell_start, ncx, ncy, ncz, h, sigma, rho_new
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
        cx, cy, cz = _cell_coords(cell[i], ncx, ncy)
        x_first = max(cx - 1, 0)
        x_last = min(cx + 1, ncx - 1)
        for zc in range(max(cz - 1, 0), min(cz + 2, ncz)):
            for yc in range(max(cy - 1, 0), min(cy + 2, ncy)):
                row = (zc * ncy + yc) * ncx
                for j in range(cell_start[row + x_first], cell_start[row + x_last + 1]):
                    if j == i or kind[j] == WALL:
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
