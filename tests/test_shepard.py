"""The Shepard filter (the paper's Eqs. 6-7) against a brute-force sum over every pair.

Both forms: the symmetric pair sum over a pair list (the default) and the gather loop over the
27 cells around each particle.

rho_i = sum_j m_j W_ij / sum_j (m_j / rho_j) W_ij over fluid i, self included once, with fluid
and buffer sources (no walls, nothing removed this step). The loop weighs every candidate of
its cell rows without a branch and selects i itself and removed particles out (the symmetric
form skips removed particles and walls as sources and destinations), so a mistake in
that selection (self counted twice, a wall or a removed particle weighed, a NaN density
leaking through a zero weight) changes the result far beyond the 1e-12 allowed here, which is
the sum's round-off with the order of its terms changed.
"""

from __future__ import annotations

import numpy as np
import pytest

from sphflow.api import build_simulation
from sphflow.config import NumericsConfig, RunConfig
from sphflow.scenes import HydrostaticTank
from sphflow.sph.kernels import kernel_value
from sphflow.sph.state import BUFFER, FLUID, GONE, WALL


def brute_force_shepard(x, y, z, rho, mass, kind, h, sigma):
    """Eqs. 6-7 summed over all pairs with numpy: fluid destinations, fluid and buffer sources."""
    sources = (kind == FLUID) | (kind == BUFFER)
    out = rho.copy()
    for i in np.flatnonzero(kind == FLUID):
        r = np.sqrt((x[i] - x) ** 2 + (y[i] - y) ** 2 + (z[i] - z) ** 2)
        w = np.array([kernel_value(r_ij, 1.0 / h, sigma) for r_ij in r])
        w[~sources] = 0.0
        out[i] = np.sum(mass * w) / np.sum(np.where(sources, mass / np.where(sources, rho, 1.0), 0.0) * w)
    return out


@pytest.mark.parametrize("pair_loop", ["symmetric", "gather"])
def test_shepard_filter_equals_the_sum_over_every_pair(pair_loop):
    # symmetric: the pair sum over a pair list (sphflow.sph.shepard); gather: the 27-cell form
    config = RunConfig(scene=HydrostaticTank(dims=3), numerics=NumericsConfig(dp=0.015, alpha=0.1))
    sim, _ = build_simulation(config)
    sim.pair_loop = pair_loop
    s = sim.state
    n = s.n_active
    rng = np.random.default_rng(7)
    fluid = np.flatnonzero(s.kind[:n] == FLUID)
    assert len(fluid) > 200 and (s.kind[:n] == WALL).any()
    # a disordered cloud with scattered densities, a few buffer sources and a few removed
    # particles (NaN density or position, as the loss check leaves a bad one until the next sort)
    for a in (s.x, s.y, s.z):
        a[fluid] += rng.uniform(-0.3, 0.3, len(fluid)) * config.numerics.dp
    s.rho[fluid] *= rng.uniform(0.97, 1.05, len(fluid))
    s.kind[fluid[::37]] = BUFFER
    sim._sort()
    fluid = np.flatnonzero(s.kind[: s.n_active] == FLUID)
    removed = fluid[5::53]
    s.kind[removed] = GONE
    s.rho[removed] = np.nan
    s.x[removed[::2]] = np.nan  # removed for a NaN position, as the loss check does too
    n = s.n_active
    args = (s.x[:n], s.y[:n], s.z[:n], s.rho[:n].copy(), s.mass[:n], s.kind[:n].copy(), sim.h, sim.sigma)
    expected = brute_force_shepard(*args)
    sim.apply_shepard_filter()
    got = s.rho[:n]
    kept = s.kind[:n] == FLUID
    assert kept.sum() > 200
    np.testing.assert_allclose(got[kept], expected[kept], rtol=1e-12, atol=0.0)
    # the filter moves a scattered field (so the comparison above is not of rho with itself)
    assert np.max(np.abs(got[kept] - args[3][kept]) / args[3][kept]) > 1e-3
    others = ~kept & ~np.isnan(args[3])
    np.testing.assert_array_equal(got[others], args[3][others])
