"""Open boundaries: the reference paper's buffer-zone inflow and a plane outflow (the paper's section 1, Figs. 4-5).

Buffer zone. Upstream of the inflow section (the plane x = x_in, normal +x) particles of kind
BUFFER form a water column: a cross-section pattern (the "template", in the (y, z) plane)
repeated in slices dp apart along x. They carry the prescribed velocity (V_b, 0, 0) and a
hydrostatic density, and only that velocity moves them (the integrator gives them no SPH
rates), while they act on fluid and wall particles as ordinary neighbours. A buffer particle
that crosses x_in becomes FLUID and keeps its velocity and density.

Two ways to feed the column:
- ``preload`` (the reference paper's way): the whole column, of length V_b t_end, is built at the start;
  nothing is generated during the run.
- ``recycle``: the column is only a few kernel supports long, and each time its tail has moved
  dp downstream a new slice is put at the upstream end, in slots of particles that left through
  the outflow (kind GONE). Memory then does not grow with simulated time.

Outflow. Fluid past the outflow plane (point p_out, unit normal n_out pointing out of the
domain) becomes GONE and is counted as outflow, not as a leak.

Counters (cumulative): ``entered`` particles that crossed x_in, ``left_outflow`` particles removed
at the outflow; with the simulation's ``lost_left_domain`` and ``lost_bad_density`` they close
the fluid count exactly: fluid(t) = fluid(0) + entered - left_outflow - lost.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .integrator import mark_gone
from .simulation import NumericalFailure
from .state import BUFFER, FLUID, GONE


# The per-particle tests below take scalars, not the arrays: a loop that calls a function taking
# the arrays in every iteration runs about 10x slower under numba (docs/performance.md, the CPU
# path after the CUDA backend's refactor); the rare writes take the arrays.


@njit(cache=True)
def is_released(kind_i, x_i, x_in):
    """Whether a particle of kind kind_i at x_i is buffer at or past x_in (it becomes fluid).

    The per-particle test of :func:`release_buffer`, shared with the CUDA backend's kernel
    (sphflow.sph.cuda_backend compiles it as a device function)."""
    return kind_i == BUFFER and x_i >= x_in


@njit(parallel=True, cache=True)
def release_buffer(n, kind, x, x_in):
    """Turn buffer particles at or past x_in into fluid; returns how many (each particle's
    verdict is its own, and the count an integer sum, so the threads' order changes nothing)."""
    released = 0
    for i in prange(n):
        if is_released(kind[i], x[i], x_in):
            kind[i] = FLUID
            released += 1
    return released


@njit(cache=True)
def is_past_outflow(kind_i, x_i, y_i, z_i, px, py, pz, nx, ny, nz):
    """Whether a particle is fluid with (r - p_out) . n_out > 0 (it leaves by the outflow).

    The per-particle test of :func:`remove_outflow`, shared with the CUDA backend."""
    return kind_i == FLUID and (x_i - px) * nx + (y_i - py) * ny + (z_i - pz) * nz > 0.0


@njit(parallel=True, cache=True)
def remove_outflow(n, kind, x, y, z, vx, vy, vz, px, py, pz, nx, ny, nz):
    """Mark fluid with (r - p_out) . n_out > 0 as GONE; returns how many (in parallel, as
    :func:`release_buffer`)."""
    removed = 0
    for i in prange(n):
        if is_past_outflow(kind[i], x[i], y[i], z[i], px, py, pz, nx, ny, nz):
            mark_gone(i, kind, vx, vy, vz)  # it leaves by the outflow
            removed += 1
    return removed


@njit(cache=True)
def place_particle(i, x_value, y_value, z_value, rho_value, velocity, velocity_z, mass_value,
                   x, y, z, vx, vy, vz, rho, mass, kind):
    """Slot i becomes a buffer particle at (x_value, y_value, z_value): the per-particle body of
    :func:`place_slice`, shared with the CUDA backend."""
    x[i] = x_value
    y[i] = y_value
    z[i] = z_value
    vx[i] = velocity
    vy[i] = 0.0
    vz[i] = velocity_z
    rho[i] = rho_value
    mass[i] = mass_value
    kind[i] = BUFFER


@njit(cache=True)
def place_slice(slots, template_y, template_z, template_rho, x_slice, velocity, velocity_z, mass_value,
                x, y, z, vx, vy, vz, rho, mass, kind):
    """Put one buffer slice at x_slice into the given GONE slots."""
    for k in range(template_y.shape[0]):
        place_particle(slots[k], x_slice, template_y[k], template_z[k], template_rho[k], velocity, velocity_z,
                       mass_value, x, y, z, vx, vy, vz, rho, mass, kind)


class BufferInflow:
    """The buffer-zone inflow of the paper's section 1 as a post-step hook of :class:`Simulation`.

    ``template_yz`` (m, shape (k, 2), z at the inflow section) and ``template_rho`` give one
    slice of the column,
    ``velocity`` is V_b [m/s], ``x_in`` the inflow section, ``x_tail`` the x of the most upstream
    slice now in the state. In ``recycle`` mode a slice is added whenever the tail has moved dp.
    """

    def __init__(self, x_in: float, x_tail: float, template_yz: np.ndarray, template_rho: np.ndarray,
                 velocity: float, dp: float, particle_mass: float, mode: str = "recycle",
                 buffer_length: float = 0.0, slope: float = 0.0):
        if mode not in ("recycle", "preload"):
            raise ValueError(f"inflow mode = {mode!r} is out of range: allowed 'recycle' or 'preload'")
        self.x_in = float(x_in)
        self.x_tail = float(x_tail)
        self.template_yz = np.ascontiguousarray(template_yz, dtype=np.float64)
        self.template_rho = np.ascontiguousarray(template_rho, dtype=np.float64)
        self.velocity = float(velocity)
        self.dp = float(dp)
        self.particle_mass = float(particle_mass)
        self.mode = mode
        self.buffer_length = float(buffer_length)  # recycle mode: length of the column [m]
        self.slope = float(slope)  # a falling invert: the column moves along (1, 0, -slope)
        self.entered = 0

    def replace_column(self, template_yz: np.ndarray, template_rho: np.ndarray, velocity: float, sim) -> None:
        """Put a new column pattern and speed in place of the buffer particles now in the state.

        Every slice of the column keeps its position along x and is refilled with the new
        pattern, and new slices use it from now on, so the discharge changes at once and
        everywhere in the buffer. Fluid is not touched.
        """
        s = sim.state
        n = s.n_total
        buffer = np.flatnonzero(s.kind[:n] == BUFFER)
        # a slice's particles share one x (they all move at the same prescribed speed)
        _, first = np.unique(np.round(s.x[buffer] / (1e-3 * self.dp)), return_index=True)
        slices = s.x[buffer][first]
        s.kind[buffer] = GONE
        s.vx[buffer] = 0.0
        s.vy[buffer] = 0.0
        s.vz[buffer] = 0.0
        self.template_yz = np.ascontiguousarray(template_yz, dtype=np.float64)
        self.template_rho = np.ascontiguousarray(template_rho, dtype=np.float64)
        self.velocity = float(velocity)
        self._place_slices(sim, slices)

    def _place_slices(self, sim, x_slices) -> None:
        """Fill GONE slots with one slice of the current column at each x of ``x_slices``."""
        s = sim.state
        k = len(self.template_yz)
        free = np.flatnonzero(s.kind[: s.n_total] == GONE)
        self.check_pool(sim, len(free), len(x_slices))
        for m, x_slice in enumerate(x_slices):
            place_slice(free[m * k:(m + 1) * k], self.template_yz[:, 0], self.slice_z(x_slice), self.template_rho,
                        float(x_slice), self.velocity, -self.slope * self.velocity, self.particle_mass,
                        s.x, s.y, s.z, s.vx, s.vy, s.vz, s.rho, s.mass, s.kind)

    def slice_z(self, x_slice: float) -> np.ndarray:
        """z of the template's particles in a slice at ``x_slice`` (the invert falls along x)."""
        return self.template_yz[:, 1] + self.slope * (self.x_in - x_slice)

    def check_pool(self, sim, free: int, slices: int) -> None:
        """Refuse to place ``slices`` slices in ``free`` GONE slots if they do not hold them."""
        k = len(self.template_yz)
        if free < k * slices:  # a gap in the column would silently change the inflow
            raise NumericalFailure(
                f"inflow particle pool exhausted at t = {sim.time:.4g} s: {free} free slots, "
                f"{k * slices} needed for {slices} slice(s) of {k} (more fluid stays in the "
                f"domain than the scene allowed for)")

    def advance(self, dt: float) -> list[float]:
        """Move the column's tail on by V_b dt; returns the x of each slice now due at the upstream
        end (recycle mode; none in preload mode). Host bookkeeping shared by both backends."""
        self.x_tail += self.velocity * dt
        if self.mode != "recycle":
            return []
        new_slices = []
        while self.x_tail - self.dp >= self.x_in - self.buffer_length:
            self.x_tail -= self.dp
            new_slices.append(self.x_tail)
        return new_slices

    def __call__(self, sim, dt: float) -> None:
        s = sim.state
        n = s.n_total  # slots filled in this hook lie past n_active until the next sort
        self.entered += release_buffer(n, s.kind, s.x, self.x_in)
        new_slices = self.advance(dt)
        if new_slices:
            self._place_slices(sim, new_slices)


class PlaneOutflow:
    """Fluid past the plane through ``point`` with outward unit ``normal`` leaves the computation."""

    def __init__(self, point, normal):
        self.point = np.asarray(point, dtype=np.float64)
        normal = np.asarray(normal, dtype=np.float64)
        self.normal = normal / math.sqrt(float(normal @ normal))
        self.left_outflow = 0

    def __call__(self, sim, dt: float) -> None:
        s = sim.state
        p, q = self.point, self.normal
        self.left_outflow += remove_outflow(s.n_active, s.kind, s.x, s.y, s.z, s.vx, s.vy, s.vz,
                                            p[0], p[1], p[2], q[0], q[1], q[2])
