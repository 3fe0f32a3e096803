"""Conservation laws of the discrete equations, which no parameter can be tuned to meet.

- Momentum: the gather loops evaluate the pair force antisymmetrically, so with gravity off
  and no walls total momentum is conserved to round-off (1e-10 of the momentum scale).
- Energy: with alpha > 0 and no inflow, kinetic + potential + elastic energy of a settling
  tank never grows (each sample <= the previous one plus 1e-9 of the total, round-off).
- Lost fluid: a particle with a NaN density is taken out and counted; the rest goes on.
- Angular momentum along a curved wall: the dynamic boundary particles push fluid (nearly) only
  along the wall's normal, so a film running round the inside of the pipe's circular wall
  without gravity keeps its angular momentum about the pipe axis (tolerances at the test).
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from sphflow.api import build_simulation
from sphflow.config import FluidConfig, NumericsConfig, RunConfig, validate
from sphflow.diagnostics.energy import energy_budget
from sphflow.scenes import HydrostaticTank
from sphflow.scenes.pipe_geometry import wall_ring
from sphflow.sph.simulation import Simulation
from sphflow.sph.state import FLUID, GONE, WALL, ParticleState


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


def test_a_body_force_moves_the_centre_of_mass_by_itself():
    """Pair forces cancel in pairs, so with a body force b and no walls the fluid's mean
    velocity grows by b t exactly (to round-off, 1e-10 of b t), whatever b's direction."""
    dp = 0.005
    state = free_blob(dp=dp)
    force = (3.0, 0.0, -4.0)
    sim = Simulation(state, (-0.5, -dp, -0.5), (0.6, dp, 0.6), 2, FluidConfig(), NumericsConfig(dp=dp, alpha=0.1,
                     shepard_every=0), body_force=force)
    n = sim.state.n_active
    before = np.array([sim.state.vx[:n].mean(), sim.state.vz[:n].mean()])
    for _ in range(20):
        sim.step()
    gained = np.array([sim.state.vx[:n].mean(), sim.state.vz[:n].mean()]) - before
    want = np.array([force[0], force[2]]) * sim.time
    assert np.abs(gained - want).max() <= 1e-10 * np.abs(want).max(), (gained, want)
    with pytest.raises(ValueError, match="body_force"):
        Simulation(free_blob(dp=dp), (-0.5, -dp, -0.5), (0.6, dp, 0.6), 2, FluidConfig(), NumericsConfig(dp=dp),
                   body_force=(1.0, float("nan"), 0.0))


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


def film_in_a_pipe_wall(dp: float, thickness: float, speed: float, diameter: float = 0.15) -> ParticleState:
    """A 2D cross-section of the pipe (its two wall rings, as the conduit scenes build them) with
    a film of the given thickness all round the inside, moving along the wall at ``speed``."""
    radius = 0.5 * diameter
    walls = wall_ring(diameter, dp, 2)  # (eta, zeta), the axis at (0, radius)
    m = int(math.ceil(radius / dp)) + 1
    grid = (np.arange(-m, m) + 0.5) * dp
    eta, zeta = (a.ravel() for a in np.meshgrid(grid, grid + radius, indexing="ij"))
    r = np.hypot(eta, zeta - radius)
    film = (r <= radius - 0.5 * dp + 1e-9) & (r > radius - 0.5 * dp - thickness)  # fluid starts dp from the wall
    eta, zeta, r = eta[film], zeta[film], r[film]
    x = np.concatenate([eta, walls[:, 0]])
    z = np.concatenate([zeta, walls[:, 1]])
    vx = np.concatenate([-(zeta - radius) / r * speed, np.zeros(len(walls))])
    vz = np.concatenate([eta / r * speed, np.zeros(len(walls))])
    kind = np.concatenate([np.full(len(eta), FLUID, np.int8), np.full(len(walls), WALL, np.int8)])
    return ParticleState(x, 0.0, z, vx, 0.0, vz, 1000.0, 1000.0 * dp**2, kind)


def test_a_film_keeps_its_angular_momentum_along_the_curved_pipe_wall():
    """A film 2 dp thick (dp = 4.5 mm, the calibration spacing) at 2 m/s round the inside of the
    D = 0.15 m wall, no gravity, alpha = 0: the wall's forces act along r_ij between particles,
    which on a wall of discrete particles has a tangential part, so they can only nearly keep
    the angular momentum about the axis. Measured (2026-12-18): 94.7% of it after 0.05 s, lost
    while the film, started at rest density, is pressed against the wall, then 0.1% more by
    0.2 s (one turn round the wall is 0.24 s). The first loss shrinks with dp at a fixed
    thickness (3.3% at 3 mm, 1.6% at 1.5 mm). Tolerances: at least 90% at 0.2 s, and at most
    1% lost from 0.05 to 0.2 s; with alpha = 0.1 on the walls, a tangential drag, the film loses
    7% in that interval."""
    dp, radius = 0.0045, 0.075
    state = film_in_a_pipe_wall(dp, 2 * dp, 2.0)
    sim = Simulation(state, (-radius - 3 * dp, -dp, -3 * dp), (radius + 3 * dp, dp, 2 * radius + 3 * dp), 2,
                     FluidConfig(gravity=0.0), NumericsConfig(dp=dp, alpha=0.0, shepard_every=35))
    n_fluid = sim.state.count(FLUID)

    def angular_momentum():
        s = sim.state
        fluid = s.kind[: s.n_active] == FLUID
        x, z = s.x[: s.n_active][fluid], s.z[: s.n_active][fluid] - radius
        return float(np.sum(x * s.vz[: s.n_active][fluid] - z * s.vx[: s.n_active][fluid]))

    start = angular_momentum()
    sim.run(0.05)
    settled = angular_momentum()
    sim.run(0.2)
    end = angular_momentum()
    assert sim.state.count(FLUID) == n_fluid  # nothing left through the wall
    assert end / start >= 0.90, (settled / start, end / start)
    assert end / settled >= 0.99, (settled / start, end / start)
