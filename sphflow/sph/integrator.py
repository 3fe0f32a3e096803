"""Three-stage predictor-corrector time integration (the paper's Eqs. 8-10) and the time step.

With F = Dv/Dt and D = Drho/Dt:

predictor (Eq. 8)   v^p = v^n + dt/2 F^n,   rho^p = rho^n + dt/2 D^n,   r^p = r^n + dt/2 v^n
corrector (Eq. 9)   v^{n+1/2} = v^n + dt/2 F^p,  rho^{n+1/2} = rho^n + dt/2 D^p,
                    r^{n+1/2} = r^n + dt/2 v^p
final (Eq. 10)      phi^{n+1} = 2 phi^{n+1/2} - phi^n   for v, rho and r

F^p and D^p are evaluated at the predicted state. Walls keep position and zero velocity and
integrate only density; buffer particles move with their own prescribed velocity and keep
their density.

XSPH (numerics.xsph_epsilon > 0; Monaghan 1989): fluid positions move with the smoothed
velocity v_hat = v + dv_hat (see equations), while the momentum equation keeps v:

predictor           r^p = r^n + dt/2 v_hat^n,        dv_hat^n from the rates at t^n
corrector           r^{n+1/2} = r^n + dt/2 v_hat^p,  dv_hat^p from the rates at the predicted state
final               r^{n+1} = 2 r^{n+1/2} - r^n = r^n + dt v_hat^p

Each position update takes the velocity the uncorrected scheme takes there, smoothed by the
XSPH sum of the same force evaluation (the SPHysics form of the predictor-corrector): the
position equation dr/dt = v_hat is then integrated by the same scheme as v and rho. The
corrector's term is the one that reaches r^{n+1}: r^{n+1} = r^n + dt v_hat^p does not depend
on r^p at all, so a correction in the predictor alone would only move the point where F^p is
evaluated and leave the new positions uncorrected. The final stage needs no term of its own
(one there on top would count the corrector's twice): it extrapolates the corrected
r^{n+1/2}. The velocities v^p and v^{n+1} are those of Eqs. 8-10, untouched by XSPH.

Variable time step (Monaghan & Kos 1999, as in SPHysics/DualSPHysics):
    dt = C min( min_i sqrt(h / |F_i|),  min_i h / (c_i + max_j |mu_ij|) )
over fluid particles, C the Courant number.
"""

from __future__ import annotations

import math

from numba import njit, prange

from .state import BUFFER, FLUID, GONE, WALL


# Each stage is a per-particle body (@njit, inline="always": the CPU loops compile as if it were
# written in place) called by a prange loop here and by one CUDA thread per particle in
# sphflow.sph.cuda_backend, which compiles the same source as device functions.


@njit(cache=True, inline="always")
def save_particle(i, x, y, z, vx, vy, vz, rho, x_n, y_n, z_n, vx_n, vy_n, vz_n, rho_n):
    """Copy particle i's state at t^n."""
    x_n[i] = x[i]
    y_n[i] = y[i]
    z_n[i] = z[i]
    vx_n[i] = vx[i]
    vy_n[i] = vy[i]
    vz_n[i] = vz[i]
    rho_n[i] = rho[i]


@njit(parallel=True, cache=True)
def save_state(n, x, y, z, vx, vy, vz, rho, x_n, y_n, z_n, vx_n, vy_n, vz_n, rho_n):
    """Copy the state at t^n, which every stage of the step starts from."""
    for i in prange(n):
        save_particle(i, x, y, z, vx, vy, vz, rho, x_n, y_n, z_n, vx_n, vy_n, vz_n, rho_n)


@njit(cache=True, inline="always")
def force_time_step(i, ax, ay, az, h):
    """Particle i's force limit sqrt(h / |a_i|) before the Courant factor; inf without force."""
    a2 = ax[i] * ax[i] + ay[i] * ay[i] + az[i] * az[i]
    return math.sqrt(h / math.sqrt(a2)) if a2 > 0.0 else math.inf


@njit(cache=True, inline="always")
def particle_time_steps(i, kind, ax, ay, az, sound, visc_rate, h):
    """Particle i's (force, sound/viscous) time-step limits before the Courant factor; inf for
    a particle that is not fluid, and for the force limit of a fluid particle without force."""
    if kind[i] != FLUID:
        return math.inf, math.inf
    return force_time_step(i, ax, ay, az, h), h / (sound[i] + visc_rate[i])


@njit(parallel=True, cache=True)
def time_step(n, kind, ax, ay, az, sound, visc_rate, signal_speed, h, courant):
    """Courant-limited dt from the force criterion and the sound-speed/viscous one,
    courant min(min_k sqrt(h / |a_k|), h / max_k (c_k + max_j |mu_kj|)) over fluid k.

    The symmetric pair loop gathers the largest c_k + |mu_kj| over its pairs itself
    (``signal_speed``, with ``visc_rate`` None); the gather loop gives each particle's
    max_j |mu_kj| (``visc_rate``, with ``signal_speed`` 0). A fluid particle without pairs still
    limits dt by its own c_k. h / max_k x_k is min_k h / x_k bit for bit (rounded division is
    monotonic), so both give the dt of :func:`particle_time_steps`.
    """
    dt_force = math.inf
    signal = signal_speed
    for i in prange(n):  # min and max are exact, so the threads' order does not change dt
        if kind[i] == FLUID:
            dt_force = min(dt_force, force_time_step(i, ax, ay, az, h))
            signal = max(signal, sound[i] if visc_rate is None else sound[i] + visc_rate[i])
    dt_sound = h / signal if signal > 0.0 else math.inf
    return courant * min(dt_force, dt_sound)


@njit(cache=True, inline="always")
def predict_particle(i, kind, half_dt, x, y, z, vx, vy, vz, rho, x_n, y_n, z_n, vx_n, vy_n, vz_n, rho_n,
                     ax, ay, az, drho, rho_floor, xsph_dvx, xsph_dvy, xsph_dvz):
    """The paper's Eq. 8 for particle i (see :func:`predictor`)."""
    k = kind[i]
    if k == FLUID:
        vx[i] = vx_n[i] + half_dt * ax[i]
        vy[i] = vy_n[i] + half_dt * ay[i]
        vz[i] = vz_n[i] + half_dt * az[i]
        rho[i] = rho_n[i] + half_dt * drho[i]
        if xsph_dvx is not None:
            x[i] = x_n[i] + half_dt * (vx_n[i] + xsph_dvx[i])
            y[i] = y_n[i] + half_dt * (vy_n[i] + xsph_dvy[i])
            z[i] = z_n[i] + half_dt * (vz_n[i] + xsph_dvz[i])
        else:
            x[i] = x_n[i] + half_dt * vx_n[i]
            y[i] = y_n[i] + half_dt * vy_n[i]
            z[i] = z_n[i] + half_dt * vz_n[i]
    elif k == WALL:
        rho[i] = max(rho_n[i] + half_dt * drho[i], rho_floor)
    elif k == BUFFER:
        x[i] = x_n[i] + half_dt * vx_n[i]
        y[i] = y_n[i] + half_dt * vy_n[i]
        z[i] = z_n[i] + half_dt * vz_n[i]


@njit(parallel=True, cache=True)
def predictor(n, kind, half_dt, x, y, z, vx, vy, vz, rho, x_n, y_n, z_n, vx_n, vy_n, vz_n, rho_n,
              ax, ay, az, drho, rho_floor, xsph_dvx, xsph_dvy, xsph_dvz):
    """The paper's Eq. 8; walls keep density >= rho_floor (0 disables the floor).

    With XSPH, fluid moves with v^n + xsph_dv* (the correction at t^n). Without it the xsph
    arguments are None and numba compiles the update without that branch.
    """
    for i in prange(n):
        predict_particle(i, kind, half_dt, x, y, z, vx, vy, vz, rho, x_n, y_n, z_n, vx_n, vy_n, vz_n, rho_n,
                         ax, ay, az, drho, rho_floor, xsph_dvx, xsph_dvy, xsph_dvz)


@njit(cache=True, inline="always")
def correct_particle(i, kind, half_dt, x, y, z, vx, vy, vz, rho, x_n, y_n, z_n, vx_n, vy_n, vz_n,
                     rho_n, ax, ay, az, drho, rho_floor, xsph_dvx, xsph_dvy, xsph_dvz):
    """The paper's Eqs. 9 and 10 for particle i (see :func:`corrector_and_final`)."""
    k = kind[i]
    if k == FLUID:
        vx_half = vx_n[i] + half_dt * ax[i]
        vy_half = vy_n[i] + half_dt * ay[i]
        vz_half = vz_n[i] + half_dt * az[i]
        rho_half = rho_n[i] + half_dt * drho[i]
        if xsph_dvx is not None:
            x_half = x_n[i] + half_dt * (vx[i] + xsph_dvx[i])
            y_half = y_n[i] + half_dt * (vy[i] + xsph_dvy[i])
            z_half = z_n[i] + half_dt * (vz[i] + xsph_dvz[i])
        else:
            x_half = x_n[i] + half_dt * vx[i]
            y_half = y_n[i] + half_dt * vy[i]
            z_half = z_n[i] + half_dt * vz[i]
        vx[i] = 2.0 * vx_half - vx_n[i]
        vy[i] = 2.0 * vy_half - vy_n[i]
        vz[i] = 2.0 * vz_half - vz_n[i]
        rho[i] = 2.0 * rho_half - rho_n[i]
        x[i] = 2.0 * x_half - x_n[i]
        y[i] = 2.0 * y_half - y_n[i]
        z[i] = 2.0 * z_half - z_n[i]
    elif k == WALL:
        rho_half = rho_n[i] + half_dt * drho[i]
        rho[i] = max(2.0 * rho_half - rho_n[i], rho_floor)
    elif k == BUFFER:
        x[i] = x_n[i] + 2.0 * half_dt * vx_n[i]
        y[i] = y_n[i] + 2.0 * half_dt * vy_n[i]
        z[i] = z_n[i] + 2.0 * half_dt * vz_n[i]


@njit(parallel=True, cache=True)
def corrector_and_final(n, kind, half_dt, x, y, z, vx, vy, vz, rho, x_n, y_n, z_n, vx_n, vy_n, vz_n,
                        rho_n, ax, ay, az, drho, rho_floor, xsph_dvx, xsph_dvy, xsph_dvz):
    """The paper's Eqs. 9 and 10; on entry v holds v^p, and the rates are those at the predicted state.

    With XSPH (xsph_dv* not None), fluid moves with v^p + xsph_dv* (the correction at the
    predicted state); the final stage extrapolates that corrected half-step position (module
    docstring).
    """
    for i in prange(n):
        correct_particle(i, kind, half_dt, x, y, z, vx, vy, vz, rho, x_n, y_n, z_n, vx_n, vy_n, vz_n,
                         rho_n, ax, ay, az, drho, rho_floor, xsph_dvx, xsph_dvy, xsph_dvz)


#: What :func:`fluid_verdict` found: kept, out of the domain box, or with a bad density/NaN.
KEPT, LEFT_DOMAIN, BAD_DENSITY = 0, 1, 2


@njit(cache=True, inline="always")
def fluid_verdict(kind_i, x_i, y_i, z_i, vx_i, vy_i, vz_i, rho_i, lo_x, lo_y, lo_z, hi_x, hi_y, hi_z,
                  rho_min, rho_max):
    """KEPT, LEFT_DOMAIN or BAD_DENSITY for a particle of kind kind_i at this state: a fluid
    particle is kept inside the box with its density in [rho_min, rho_max] (NaN fails every
    test); any other kind is kept.

    Scalars in, a code out: a body that takes the arrays made numba's serial CPU loop around it
    many times slower than the loop written in place (docs/performance.md)."""
    if kind_i != FLUID:
        return KEPT
    inside = (lo_x <= x_i <= hi_x) and (lo_y <= y_i <= hi_y) and (lo_z <= z_i <= hi_z)
    sane = rho_min <= rho_i <= rho_max
    if inside and sane and vx_i == vx_i and vy_i == vy_i and vz_i == vz_i:
        return KEPT
    return BAD_DENSITY if inside else LEFT_DOMAIN


@njit(cache=True, inline="always")
def mark_gone(i, kind, vx, vy, vz):
    """Take particle i out of the flow: GONE, at rest."""
    kind[i] = GONE
    vx[i] = 0.0
    vy[i] = 0.0
    vz[i] = 0.0


@njit(cache=True, inline="always")
def check_particle(i, kind, x, y, z, vx, vy, vz, lo_x, lo_y, lo_z, hi_x, hi_y, hi_z, rho, rho_min, rho_max):
    """:func:`fluid_verdict` for particle i, marking it GONE unless KEPT; returns the verdict
    (the CUDA backend's per-thread body; the CPU loop below calls the same two functions)."""
    found = fluid_verdict(kind[i], x[i], y[i], z[i], vx[i], vy[i], vz[i], rho[i], lo_x, lo_y, lo_z, hi_x, hi_y,
                          hi_z, rho_min, rho_max)
    if found != KEPT:
        mark_gone(i, kind, vx, vy, vz)
    return found


@njit(parallel=True, cache=True)
def remove_lost_fluid(n, kind, x, y, z, vx, vy, vz, lo_x, lo_y, lo_z, hi_x, hi_y, hi_z, rho, rho_min, rho_max):
    """Mark fluid outside the box or with density outside [rho_min, rho_max] as GONE.

    Written so that NaN fails every test and is removed too (no fastmath here).
    Returns (left_domain, bad_density) counts for this call. Each particle's verdict is its
    own, so the threads may take them in any order.
    """
    left = 0
    bad = 0
    for i in prange(n):
        found = fluid_verdict(kind[i], x[i], y[i], z[i], vx[i], vy[i], vz[i], rho[i], lo_x, lo_y, lo_z, hi_x,
                              hi_y, hi_z, rho_min, rho_max)
        if found != KEPT:
            mark_gone(i, kind, vx, vy, vz)
        left += int(found == LEFT_DOMAIN)
        bad += int(found == BAD_DENSITY)
    return left, bad
