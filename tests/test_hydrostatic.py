"""Hydrostatic tank, 2D and 3D: after settling, P = rho0 g (H - z) in the lower half.

Tolerance: mean relative error < 5% over fluid below H/2 (the solver issue's figure). A WCSPH
column with dynamic boundaries keeps acoustic noise of a few per cent of rho0 g H; alpha = 0.1
damps it within the simulated time. The free surface (upper half) is left out because the
kernel truncation there biases density by design. Mass is conserved exactly: no particle
may be lost and every particle keeps its mass.
"""

import pytest

from sphflow.checks.hydrostatic import run_hydrostatic_tank


@pytest.mark.parametrize("dims, dp, t_end", [(2, 0.004, 0.5), (3, 0.01, 0.3)])
def test_settled_column_has_hydrostatic_pressure(dims, dp, t_end):
    r = run_hydrostatic_tank(dims=dims, dp=dp, t_end=t_end)
    assert r.mean_relative_error < 0.05
    assert r.crossed_walls == 0
    assert r.fluid_after == r.fluid_before
    assert r.mass_after == r.mass_before  # exact: particles carry fixed masses
    # "Settled": residual motion well below the long-wave speed sqrt(g H) ~ 1 m/s.
    assert r.max_speed < 0.05
