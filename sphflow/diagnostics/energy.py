"""Mechanical energy of the particle system: kinetic + gravitational + elastic.

For the Tait EOS the elastic (compression) energy per unit mass is

    e(rho) = int_{rho0}^{rho} P / rho'^2 drho'
           = B [ (rho^(gamma-1) - rho0^(gamma-1)) / ((gamma - 1) rho0^gamma) + 1/rho - 1/rho0 ],

which is >= 0 with its minimum 0 at rho0. The semi-discrete SPH equations of the paper's Eq. 2 with
dynamic boundary particles conserve the sum of fluid kinetic, fluid potential and (fluid +
wall) elastic energy; artificial viscosity with alpha > 0 can only remove energy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..config import FluidConfig
from ..sph.state import FLUID, WALL, ParticleState


def elastic_energy_per_mass(rho, fluid: FluidConfig):
    """e(rho) [J/kg] for Tait's equation of state (see module docstring)."""
    rho = np.asarray(rho, dtype=np.float64)
    g, r0, b = fluid.gamma, fluid.rho0, fluid.tait_b
    return b * ((rho ** (g - 1.0) - r0 ** (g - 1.0)) / ((g - 1.0) * r0**g) + 1.0 / rho - 1.0 / r0)


@dataclass(frozen=True)
class EnergyBudget:
    kinetic: float
    potential: float
    elastic: float

    @property
    def total(self) -> float:
        return self.kinetic + self.potential + self.elastic


def energy_budget(state: ParticleState, fluid: FluidConfig, z_ref: float = 0.0) -> EnergyBudget:
    """Energies [J] of the active particles; potential energy measured from z = z_ref."""
    n = state.n_active
    kind = state.kind[:n]
    f = kind == FLUID
    w = kind == WALL
    m = state.mass[:n]
    v2 = state.vx[:n] ** 2 + state.vy[:n] ** 2 + state.vz[:n] ** 2
    kinetic = 0.5 * float(np.sum(m[f] * v2[f]))
    potential = fluid.gravity * float(np.sum(m[f] * (state.z[:n][f] - z_ref)))
    elastic = float(np.sum(m[f | w] * elastic_energy_per_mass(state.rho[:n][f | w], fluid)))
    return EnergyBudget(kinetic, potential, elastic)
