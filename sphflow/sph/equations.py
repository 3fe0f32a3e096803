"""The SPH equations of the paper's section 1, as gather loops over the sorted cell list.

For each destination particle i, the sum runs over sources j within 2h:

continuity (the paper's Eq. 2a)   D rho_i / Dt = sum_j m_j v_ij . grad_i W_ij
momentum   (the paper's Eq. 2b)   D v_i / Dt   = - sum_j m_j (P_j/rho_j^2 + P_i/rho_i^2 + Pi_ij) grad_i W_ij + g
artificial viscosity (Eq. 3, Monaghan 1992)
                           Pi_ij = - alpha c_ij mu_ij / rho_ij  if v_ij . r_ij < 0, else 0,
                           mu_ij = h v_ij . r_ij / (r_ij^2 + 0.01 h^2),
                           c_ij = (c_i + c_j)/2, rho_ij = (rho_i + rho_j)/2,

with v_ij = v_i - v_j and r_ij = r_i - r_j. Two options of NumericsConfig, both off by default
(the reference paper's text names neither; the DualSPHysics it ran had both on):

tensile correction (Monaghan 2000), ``tensile_correction``: the pressure term becomes
                           P_j/rho_j^2 + P_i/rho_i^2 + R_ij f_ij^4,  f_ij = W_ij / W(dp),
                           R_ij = R_i + R_j,  R_i = 0.2 |P_i|/rho_i^2 if P_i < 0,
                                              R_i = 0.01 P_i/rho_i^2  otherwise
                           (:func:`tensile_coefficient`, :func:`tensile_term`);
XSPH (Monaghan 1989), ``xsph_epsilon`` = eps > 0: the velocity the particle moves with,
                           v_hat_i = v_i + eps sum_j (m_j / rho_ij) (v_j - v_i) W_ij,
                           rho_ij = (rho_i + rho_j)/2, over fluid j only; the loops store
                           v_hat_i - v_i (:func:`xsph_factor`) and the integrator moves
                           positions with it, while the momentum keeps v.

Wall particles (dynamic boundary particles)
take the continuity sum only (:func:`wall_continuity`); buffer particles take no sum (nothing
acts on them) but act as sources on everyone else. Each i is written by one thread only, so
the loops are race-free. The cell sort (see neighbours) puts the moving particles (fluid and
buffer, mixed in cell order) before the walls, and gone particles last, so each function runs
over one contiguous block. Coordinates, velocities, rates, cell counts and the gravity vector
(g_x, g_y, g_z) [m/s^2] are passed in the grid's axis order (neighbours.CellGrid.axes).

These gather loops are the reference form; the time step uses the symmetric pair loop of
pair_loop by default, which evaluates each pair once and is tested against them.

Shepard filter (the paper's Eqs. 6-7): rho_i = sum_j m_j W_ij / sum_j (m_j/rho_j) W_ij, self included.
"""

from __future__ import annotations

import math

from numba import njit, prange

from .kernels import grad_factor, kernel_value
from .state import FLUID, GONE

#: eta^2 = 0.01 h^2 keeps mu_ij finite when two particles nearly coincide (the paper's Eq. 3).
ETA2_COEF = 0.01

#: Tensile correction (Monaghan 2000, "SPH without a tensile instability", J. Comput. Phys.
#: 159): R_i = eps |P_i|/rho_i^2 with eps = 0.2 where P_i < 0 (his value for the cubic spline
#: with n = 4), and a small 0.01 P_i/rho_i^2 where P_i > 0; these are also the factors the
#: DualSPHysics of the reference paper's time coded (JSphCpu::PreInteraction_Forces, v2.0: Tensil =
#: P/rho^2 * (P > 0 ? 0.01 : -0.2)), with R_ij = R_i + R_j and f_ij^4 in every pair that takes
#: the pressure term, walls included.
TENSILE_EPS_NEGATIVE = 0.2
TENSILE_EPS_POSITIVE = 0.01


# The two helpers below are written as selects, not branches: in a disordered flow the sign of
# v_ij . r_ij and which of two rates is larger change unpredictably from pair to pair, and a
# mispredicted branch in the pair loop costs more than evaluating both sides (measured:
# docs/performance.md, "Measurements behind choices in the code").


@njit(cache=True, inline="always")
def monaghan_viscosity(alpha, c_i, c_j, rho_i, rho_j, mu):
    """Pi_ij of the paper's Eq. 3: -alpha c_ij mu_ij / rho_ij for approaching pairs (mu_ij < 0), else 0.

    c_ij and rho_ij are the means of i and j; their factors 1/2 cancel.
    """
    mu_approaching = mu if mu < 0.0 else 0.0
    return -alpha * (c_i + c_j) * mu_approaching / (rho_i + rho_j)


@njit(cache=True, inline="always")
def larger(a, b):
    """max(a, b) for the viscous time-step rate, as a select."""
    return a if a > b else b


@njit(cache=True, inline="always")
def tensile_coefficient(p_over_rho2):
    """R_i of Monaghan (2000): 0.2 |P_i|/rho_i^2 for P_i < 0, 0.01 P_i/rho_i^2 otherwise.

    Both are >= 0: the term only ever adds repulsion.
    """
    return p_over_rho2 * (TENSILE_EPS_POSITIVE if p_over_rho2 > 0.0 else -TENSILE_EPS_NEGATIVE)


@njit(cache=True, inline="always")
def tensile_term(w, inv_w_dp, r_i, r_j):
    """R_ij f_ij^n with R_ij = R_i + R_j, f_ij = W_ij / W(dp) and n = 4 (Monaghan 2000).

    f_ij is 1 at the initial spacing and grows as two particles close in, so the repulsion
    acts on the pairs that clump and fades for those at or beyond dp.
    """
    f = w * inv_w_dp
    f2 = f * f
    return (r_i + r_j) * f2 * f2


@njit(cache=True, inline="always")
def xsph_factor(eps, m_j, w, rho_i, rho_j):
    """eps m_j W_ij / rho_ij with rho_ij = (rho_i + rho_j)/2: j's weight in i's XSPH sum."""
    return 2.0 * eps * m_j * w / (rho_i + rho_j)


@njit(cache=True, inline="always")
def search_box(key, ncx, ncy, ncz, reach):
    """First and last cell index along x, y and z of the block around a particle's cell."""
    c = key % (ncx * ncy * ncz)  # walls carry an offset of ncells in their key, see neighbours
    t = c // ncx
    cx, cy, cz = c - t * ncx, t % ncy, t // ncy
    return (max(cx - reach, 0), min(cx + reach, ncx - 1), max(cy - reach, 0), min(cy + reach, ncy - 1),
            max(cz - reach, 0), min(cz + reach, ncz - 1))


# The per-particle bodies below are the physics of the gather loops; the loops (here with
# prange, in sphflow.sph.cuda_backend one CUDA thread per particle) only call them. They are
# plain @njit functions with inline="always", so the CPU loops compile to the same code as with
# the bodies written in place (with the loop's fastmath), and the CUDA backend compiles the same
# Python source as device functions (sphflow.sph.cuda_backend.device_function).


@njit(cache=True, inline="always")
def fluid_particle(
    i, x, y, z, vx, vy, vz, rho, mass, kind, p_over_rho2, sound, cell, cell_start, near_walls, grid, h, sigma,
    alpha, gravity, ax, ay, az, drho, visc_rate, inv_w_dp, xsph_eps, xsph_dvx, xsph_dvy, xsph_dvz,
):
    """The rates of moving particle i (see :func:`fluid_rates`); returns its number of i-j
    evaluations within the support (0 for a buffer particle, whose rates are set to zero).

    ``grid`` is (ncx, ncy, ncz, reach) and ``gravity`` (g_x, g_y, g_z): packed so that a call
    has at most 30 arguments (CPython calls with more through a tuple, *args, which numba cannot
    inline).
    """
    if kind[i] != FLUID:
        ax[i] = 0.0
        ay[i] = 0.0
        az[i] = 0.0
        drho[i] = 0.0
        visc_rate[i] = 0.0
        if xsph_dvx is not None:
            xsph_dvx[i] = 0.0
            xsph_dvy[i] = 0.0
            xsph_dvz[i] = 0.0
        return 0
    ncx, ncy, ncz, reach = grid
    g_x, g_y, g_z = gravity
    inv_h = 1.0 / h
    support2 = 4.0 * h * h
    eta2 = ETA2_COEF * h * h
    tiny2 = 1e-12 * h * h
    ncells = ncx * ncy * ncz
    x_i, y_i, z_i = x[i], y[i], z[i]
    vx_i, vy_i, vz_i = vx[i], vy[i], vz[i]
    rho_i, p_i, c_i = rho[i], p_over_rho2[i], sound[i]
    r_i = tensile_coefficient(p_i)
    ax_i = 0.0
    ay_i = 0.0
    az_i = 0.0
    drho_i = 0.0
    visc_i = 0.0
    xsph_x_i = 0.0
    xsph_y_i = 0.0
    xsph_z_i = 0.0
    count_i = 0
    x_first, x_last, y_first, y_last, z_first, z_last = search_box(cell[i], ncx, ncy, ncz, reach)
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
                    r = math.sqrt(r2)
                    f = grad_factor(r, inv_h, sigma)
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
                    if inv_w_dp is not None:  # tensile correction
                        pressure_viscous += tensile_term(
                            kernel_value(r, inv_h, sigma), inv_w_dp, r_i, tensile_coefficient(p_over_rho2[j]))
                    if xsph_dvx is not None and kind[j] == FLUID:
                        # (m_j / rho_ij) (v_j - v_i) W_ij = -(m_j / rho_ij) v_ij W_ij
                        s_xsph = xsph_factor(xsph_eps, m_j, kernel_value(r, inv_h, sigma), rho_i, rho[j])
                        xsph_x_i -= s_xsph * dvx
                        xsph_y_i -= s_xsph * dvy
                        xsph_z_i -= s_xsph * dvz
                    s = -m_j * pressure_viscous * f
                    ax_i += s * dx
                    ay_i += s * dy
                    az_i += s * dz
    ax[i] = ax_i + g_x
    ay[i] = ay_i + g_y
    az[i] = az_i + g_z
    drho[i] = drho_i
    visc_rate[i] = visc_i
    if xsph_dvx is not None:
        xsph_dvx[i] = xsph_x_i
        xsph_dvy[i] = xsph_y_i
        xsph_dvz[i] = xsph_z_i
    return count_i


@njit(parallel=True, fastmath=True, cache=True)
def fluid_rates(
    first, last, x, y, z, vx, vy, vz, rho, mass, kind, p_over_rho2, sound,
    cell, cell_start, near_walls, ncx, ncy, ncz, reach, h, sigma, alpha, g_x, g_y, g_z,
    ax, ay, az, drho, visc_rate, inv_w_dp, xsph_eps, xsph_dvx, xsph_dvy, xsph_dvz,
):
    """Continuity, momentum and artificial viscosity (the paper's Eqs. 2-3) for fluid i in first..last-1.

    Sources are moving particles (fluid, buffer) and walls. Buffer particles in the range get
    zero rates: their motion is prescribed. Returns the number of i-j evaluations within the
    support.

    Options, each None when off: ``inv_w_dp`` = 1/W(dp) adds Monaghan's
    artificial pressure R_ij f_ij^4 to the pressure term of every pair; with xsph_dv* arrays,
    they receive v_hat_i - v_i of XSPH with factor ``xsph_eps`` for fluid i (zero for buffer
    particles in the range). XSPH sums over fluid j only: walls and buffer particles are no
    fluid state to smooth towards. (The DualSPHysics of the reference paper's time summed it over every
    pair of its force loop, so dynamic boundary particles, at rest, pulled a fluid particle's
    displacement towards zero next to a wall; here they do not.) An option left out is None,
    and numba compiles the function without its code (it prunes ``if arg is not None``
    branches of an argument typed None), so the default run is the same machine code as
    without the options.
    """
    n_pairs = 0
    for i in prange(first, last):
        n_pairs += fluid_particle(
            i, x, y, z, vx, vy, vz, rho, mass, kind, p_over_rho2, sound, cell, cell_start, near_walls,
            (ncx, ncy, ncz, reach), h, sigma, alpha, (g_x, g_y, g_z),
            ax, ay, az, drho, visc_rate, inv_w_dp, xsph_eps, xsph_dvx, xsph_dvy, xsph_dvz)
    return n_pairs


@njit(cache=True, inline="always")
def wall_particle(i, x, y, z, vx, vy, vz, mass, cell, cell_start, ncx, ncy, ncz, reach, h, sigma, drho):
    """Continuity of wall particle i (see :func:`wall_continuity`); returns its number of i-j
    evaluations within the support."""
    inv_h = 1.0 / h
    support2 = 4.0 * h * h
    x_i, y_i, z_i = x[i], y[i], z[i]
    drho_i = 0.0
    count_i = 0
    x_first, x_last, y_first, y_last, z_first, z_last = search_box(cell[i], ncx, ncy, ncz, reach)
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
    return count_i


@njit(parallel=True, fastmath=True, cache=True)
def wall_continuity(
    first, last, x, y, z, vx, vy, vz, mass, cell, cell_start, ncx, ncy, ncz, reach, h, sigma, drho,
):
    """Continuity (the paper's Eq. 2a) for dynamic boundary particles first..last-1.

    Walls are at rest, so only moving sources (fluid, buffer) contribute. Returns the number of
    i-j evaluations within the support.
    """
    n_pairs = 0
    for i in prange(first, last):
        n_pairs += wall_particle(i, x, y, z, vx, vy, vz, mass, cell, cell_start, ncx, ncy, ncz, reach, h, sigma,
                                 drho)
    return n_pairs


@njit(cache=True, inline="always")
def shepard_particle(i, x, y, z, rho, mass, kind, cell, cell_start, ncx, ncy, ncz, reach, h, sigma, rho_new):
    """Shepard-filtered density of particle i into rho_new[i] (see :func:`shepard_density`)."""
    if kind[i] != FLUID:
        rho_new[i] = rho[i]
        return
    inv_h = 1.0 / h
    w_self = kernel_value(0.0, inv_h, sigma)
    x_i, y_i, z_i = x[i], y[i], z[i]
    numerator = mass[i] * w_self
    denominator = mass[i] / rho[i] * w_self
    x_first, x_last, y_first, y_last, z_first, z_last = search_box(cell[i], ncx, ncy, ncz, reach)
    for zc in range(z_first, z_last + 1):
        for yc in range(y_first, y_last + 1):
            row = (zc * ncy + yc) * ncx  # moving ranges only: walls are not sources here
            # no branch in the row, so that the compiler can vectorise it (docs/performance.md):
            # every candidate is weighed, W = 0 outside the support; i itself (counted above)
            # and particles removed this step (GONE, not yet sorted out, their density may be
            # NaN) are selected out, weight and density both, as 0 * NaN would not be 0
            for j in range(cell_start[row + x_first], cell_start[row + x_last + 1]):
                dx = x_i - x[j]
                dy = y_i - y[j]
                dz = z_i - z[j]
                source = (j != i) & (kind[j] != GONE)
                w = kernel_value(math.sqrt(dx * dx + dy * dy + dz * dz), inv_h, sigma)
                w = w if source else 0.0
                rho_j = rho[j] if source else 1.0
                numerator += mass[j] * w
                denominator += mass[j] / rho_j * w
    rho_new[i] = numerator / denominator


@njit(parallel=True, fastmath=True, error_model="numpy", cache=True)
def shepard_density(
    n_active, x, y, z, rho, mass, kind, cell, cell_start, ncx, ncy, ncz, reach, h, sigma, rho_new
):
    """Shepard-filtered density (the paper's Eqs. 6-7) of fluid particles into rho_new.

    Sources are fluid and buffer particles. Walls are left out because their density is not
    a fluid state (it rises to repel); mixing it in would pull near-wall fluid towards it.
    The kernel deficiency near walls and the free surface cancels in the ratio.
    """
    for i in prange(n_active):
        shepard_particle(i, x, y, z, rho, mass, kind, cell, cell_start, ncx, ncy, ncz, reach, h, sigma, rho_new)
