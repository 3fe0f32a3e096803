"""Particle state as a structure of arrays, and the particle kinds.

Kinds (int8):
- FLUID: moved by the SPH equations.
- WALL: dynamic boundary particle (Crespo et al. 2007): fixed position, density from continuity,
  pressure from the EOS; it repels fluid through the pressure term.
- BUFFER: inflow particle moved only by its prescribed velocity; it acts on others but nothing
  acts on it (the paper's section 1, buffer zone).
- GONE: taken out of the computation (left the domain, or its density left the sane range).
  The cell sort moves gone particles behind the active ones, so loops run over ``n_active``.
"""

from __future__ import annotations

import numpy as np

FLUID = 0
WALL = 1
BUFFER = 2
GONE = 3

KIND_NAMES = {FLUID: "fluid", WALL: "wall", BUFFER: "buffer", GONE: "gone"}


class ParticleState:
    """All per-particle arrays. Positions in m, velocities in m/s, density in kg/m^3, mass in kg."""

    #: Arrays that travel with a particle when the cell sort reorders them. The sort gathers
    #: each into a spare buffer that then replaces it (neighbours.sort_by_cell), so read them
    #: from the state after each sort; a reference kept across a step goes stale.
    CARRIED = ("x", "y", "z", "vx", "vy", "vz", "rho", "mass", "kind", "pid")
    #: What a parked slot (GONE, after the last particle that is not) keeps through a sort. Its
    #: other carried values are undefined: the sort does not copy them (neighbours.sort_by_cell),
    #: and whatever takes a slot from the pool writes them all (open_boundaries.place_particle).
    PARKED_KEEPS = ("kind", "pid")

    def __init__(self, x, y, z, vx, vy, vz, rho, mass, kind):
        n = len(x)
        as_f = lambda a: np.ascontiguousarray(np.broadcast_to(np.asarray(a, dtype=np.float64), (n,))).copy()
        self.x, self.y, self.z = as_f(x), as_f(y), as_f(z)
        self.vx, self.vy, self.vz = as_f(vx), as_f(vy), as_f(vz)
        self.rho, self.mass = as_f(rho), as_f(mass)
        self.kind = np.ascontiguousarray(np.asarray(kind, dtype=np.int8)).copy()
        if self.kind.shape != (n,):
            raise ValueError(f"kind has shape {self.kind.shape}, expected ({n},)")
        self.pid = np.arange(n, dtype=np.int32)
        # State at the start of the step (t^n), needed by every stage of Eqs. 8-10.
        self.x_n, self.y_n, self.z_n = np.empty(n), np.empty(n), np.empty(n)
        self.vx_n, self.vy_n, self.vz_n = np.empty(n), np.empty(n), np.empty(n)
        self.rho_n = np.empty(n)
        # Rates from the latest force evaluation.
        self.ax, self.ay, self.az = np.zeros(n), np.zeros(n), np.zeros(n)
        self.drho = np.zeros(n)
        self.visc_rate = np.zeros(n)  # max_j |h v_ij.r_ij / (r_ij^2 + eta^2)|, for the time step
        # Per-evaluation EOS terms.
        self.p_over_rho2 = np.zeros(n)
        self.sound = np.zeros(n)
        # Cell of each particle (sorted order) and scratch buffers for reordering and filters.
        self.cell = np.zeros(n, dtype=np.int32)
        self.order = np.zeros(n, dtype=np.int32)
        self.scratch = np.zeros(n)
        self.scratch_shepard = np.zeros(n)  # the Shepard filter's second sum (sphflow.sph.shepard)
        self.scratch_i8 = np.zeros(n, dtype=np.int8)
        self.scratch_i32 = np.zeros(n, dtype=np.int32)
        # XSPH velocity correction v_hat - v of the latest force evaluation (numerics.xsph_epsilon);
        # empty until enable_xsph, so that runs without XSPH carry no memory for it.
        self.xsph_dvx = self.xsph_dvy = self.xsph_dvz = np.zeros(0)
        self.n_active = n

    def __setstate__(self, d):
        self.__dict__.update(d)
        if "scratch_shepard" not in d:  # a checkpoint of a version before it
            self.scratch_shepard = np.zeros(self.n_total)

    def enable_xsph(self) -> None:
        """Allocate the XSPH correction arrays (zero), once."""
        n = self.n_total
        if self.xsph_dvx.shape != (n,):
            self.xsph_dvx, self.xsph_dvy, self.xsph_dvz = np.zeros(n), np.zeros(n), np.zeros(n)

    @property
    def n_total(self) -> int:
        return len(self.x)

    def count(self, kind: int) -> int:
        return int(np.count_nonzero(self.kind[: self.n_active] == kind))

    def nbytes(self) -> int:
        """Bytes held by the per-particle arrays."""
        return sum(a.nbytes for a in vars(self).values() if isinstance(a, np.ndarray))
