"""Conservation laws of the discrete equations, which no parameter can be tuned to meet.

- Momentum: the gather loops evaluate the pair force antisymmetrically, so with gravity off
  and no walls total momentum is conserved to round-off (1e-10 of the momentum scale).
- Energy: with alpha > 0 and no inflow, kinetic + potential + elastic energy of a settling
  tank never grows (each sample <= the previous one plus 1e-9 of the total, round-off).
- Lost fluid: a particle with a NaN density is taken out and counted; the rest goes on.
"""

from dataclasses import replace

import numpy as np
import pytest

from sphflow.api import build_simulation
from sphflow.config import FluidConfig, NumericsConfig, RunConfig, validate
from sphflow.diagnostics.energy import energy_budget
from sphflow.scenes import HydrostaticTank
from sphflow.sph.simulation import Simulation
from sphflow.sph.state import FLUID, GONE, ParticleState


def free_blob(n_side=20, dp=0.005, seed=1):
    rng = np.random.default_rng(seed)
    g = (np.arange(n_side) + 0.5) * dp
    x, z = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    n = len(x)
    rho = 1000.0 * (1 + 0.01 * rng.standard_normal(n))
    v = 0.1 * rng.standard_normal((n, 2))
    state = ParticleState(x, 0.0, z, v[:, 0], 0.0, v[:, 1], rho, 1000.0 * dp**2, np.full(n, FLUID))
    return state


def test_momentum_is_conserved_without_gravity_and_walls():
    dp = 0.005
    state = free_blob(dp=dp)
    fluid = FluidConfig(gravity=0.0)
    numerics = NumericsConfig(dp=dp, alpha=0.1, shepard_every=0)
    sim = Simulation(state, (-0.5, -dp, -0.5), (0.6, dp, 0.6), 2, fluid, numerics)

    def momentum():
        s = sim.state
        n = s.n_active
        return np.array([np.sum(s.mass[:n] * s.vx[:n]), np.sum(s.mass[:n] * s.vz[:n])])

    scale = np.sum(state.mass) * 0.1
    p0 = momentum()
    for _ in range(200):
        sim.step()
    assert sim.lost_left_domain == 0 and sim.lost_bad_density == 0
    assert np.all(np.abs(momentum() - p0) < 1e-10 * scale)


def test_energy_never_grows_in_a_settling_tank():
    config = RunConfig(scene=HydrostaticTank(dims=2), numerics=NumericsConfig(dp=0.004, alpha=0.1))
    sim, _ = build_simulation(config)
    sim.state.rho[:] = config.fluid.rho0  # start uncompressed, so the column has to settle
    energies = []
    sim.run(0.2, sample=lambda s: energies.append(energy_budget(s.state, config.fluid).total), sample_interval=0.002)
    e = np.array(energies)
    assert len(e) > 50
    assert np.all(np.diff(e) <= 1e-9 * abs(e[0]))
    assert e[-1] < e[0]  # and something was dissipated


@pytest.mark.parametrize("shepard_every", [35, 1])  # 1: the filter runs right after the removal
def test_nan_density_particle_is_removed_and_counted(shepard_every):
    config = RunConfig(scene=HydrostaticTank(dims=2),
                       numerics=NumericsConfig(dp=0.005, alpha=0.1, shepard_every=shepard_every))
    sim, _ = build_simulation(config)
    s = sim.state
    victim = int(np.flatnonzero(s.kind == FLUID)[10])
    s.rho[victim] = np.nan
    for _ in range(5):
        sim.step()
    assert sim.lost_bad_density + sim.lost_left_domain == 1
    n = s.n_active
    assert np.isfinite(s.rho[:n]).all() and np.isfinite(s.x[:n]).all()
    assert (s.kind == GONE).sum() == 1


def test_shepard_filter_ignores_fluid_removed_earlier_in_the_step():
    # A particle flagged GONE after the corrector is still inside the cell ranges until the next
    # sort; the filter that may run in between must not read its (NaN) density.
    config = RunConfig(scene=HydrostaticTank(dims=2), numerics=NumericsConfig(dp=0.005, alpha=0.1))
    sim, _ = build_simulation(config)
    s = sim.state
    victim = int(np.flatnonzero(s.kind[: s.n_active] == FLUID)[40])
    s.kind[victim] = GONE
    s.rho[victim] = np.nan
    sim.apply_shepard_filter()
    fluid = s.kind[: s.n_active] == FLUID
    assert np.isfinite(s.rho[: s.n_active][fluid]).all()
