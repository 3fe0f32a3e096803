"""The section probe's depth reading (colour function) against surfaces whose level is known exactly.

- The prefilled upstream reach of the calibration scene is a lattice whose top row sits dp/2
  below h0 = 0.09 m (h0/dp is a whole number at 4.5, 7.5 and 15 mm), so at t = 0 the water
  surface is exactly h0. The gauge must read it within 0.1 dp: the colour function of a
  half-space lattice is 0.4993 at its surface (h = dp), which puts the 1/2 level 0.001 dp
  off; 0.1 dp leaves room for the lattice's lateral truncation by the pipe wall and the
  linear interpolation between levels dp/8 apart, and is a quarter of the error the probe had
  when it summed only its 2 dp particle band (0.0883 m at 4.5 mm, 0.38 dp low).
- The hydrostatic tank (3D) at t = 0: a lattice of depth H read on its centre line.
- A buffer column with a partial top row (sphflow.scenes.gauge_matching.column_with: full
  rows, then part of the next row spread evenly over the width) swept along the straight
  upstream reach: the gauge should read the column's own surface, Column.top (the top of its
  full rows plus the partial row's share of a row), within 0.1 dp for every partial row, as
  the gauge match moves the column in such sub-row steps. It does not (strict xfail, see
  docs/method.md "The gauge cannot see a partial top row"): the centreline line reads the row
  below, or the row above once a particle of the row sits near the centre, up to 0.48 dp off.
"""

import math

import numpy as np
import pytest

from sphflow.api import build_simulation
from sphflow.config import NumericsConfig, RunConfig, TimeConfig
from sphflow.diagnostics.sections import (LEVEL_STEP_DP, Section, SectionProbe, colour_profile,
                                          colour_surface_level)
from sphflow.scenes.gauge_matching import _full_columns, column_with
from sphflow.sph.state import ParticleState
from sphflow.scenefile import load_scene_file
from sphflow.scenes import HydrostaticTank
from sphflow.sph.kernels import kernel_sigma
from sphflow.sph.state import FLUID


@pytest.mark.parametrize("dp", [0.015, 0.0075, 0.0045])
def test_prefilled_column_reads_h0_at_the_gauge(dp):
    config = load_scene_file("studies/scenes/calibration_helical.toml", {"numerics.dp": dp})
    sim, setup = build_simulation(config)
    facts = setup.facts
    gauge = [sec.kind for sec in facts.sections].index("gauge")
    depth = facts.probe.sample(sim.state)["depth"][gauge]
    assert abs(depth - facts.h0) < 0.1 * dp, f"gauge reads {depth:.5f} m for h0 = {facts.h0} m at dp = {dp}"


def test_hydrostatic_tank_surface_reads_its_depth():
    dp = 0.01
    scene = HydrostaticTank(dims=3)
    sim, _ = build_simulation(RunConfig(scene=scene, numerics=NumericsConfig(dp=dp), time=TimeConfig(t_end=0.1)))
    st = sim.state
    fluid = st.kind[: st.n_active] == FLUID
    x, y, z = (a[: st.n_active][fluid] for a in (st.x, st.y, st.z))
    volume = st.mass[: st.n_active][fluid] / st.rho[: st.n_active][fluid]
    h = sim.h
    levels = np.arange(0.0, 2.0 * scene.water_depth, LEVEL_STEP_DP * dp)
    profile = colour_profile(x, y, z, volume, 0.5 * scene.width, 0.5 * scene.breadth, levels, h,
                             kernel_sigma(h, 3))
    assert abs(colour_surface_level(profile, levels) - scene.water_depth) < 0.1 * dp


def test_surface_level_interpolates_between_levels():
    levels = np.array([0.0, 1.0, 2.0, 3.0])
    assert colour_surface_level(np.array([1.0, 0.9, 0.3, 0.0]), levels) == pytest.approx(1.0 + 0.4 / 0.6)
    assert colour_surface_level(np.array([1.0, 1.0, 1.0, 0.6]), levels) == 3.0  # wet to the top
    assert math.isnan(colour_surface_level(np.array([0.4, 0.1, 0.0, 0.0]), levels))


def _column_slab(column, centreline, s_gauge, dp, h):
    """Slices of ``column`` dp apart along the straight reach, covering the colour band around s_gauge."""
    half = int(math.ceil(2.5 * h / dp)) + 1
    x = s_gauge + dp * np.arange(-half, half + 1)
    n = len(column.template)
    px = np.repeat(x, n)
    py = np.tile(column.template[:, 0], len(x))
    pz = np.tile(column.template[:, 1], len(x)) + centreline.invert_z(px)
    count = len(px)
    return ParticleState(px, py, pz, np.zeros(count), 0.0, np.zeros(count), np.full(count, 1000.0),
                         np.full(count, 1000.0 * dp**3), np.full(count, FLUID, np.int8))


@pytest.mark.xfail(strict=True, reason=(
    "open (issue 17): the gauge reads one vertical line on the centreline, as a DualSPHysics gauge "
    "point does, and a partial top row spread over the width is invisible to it until a particle "
    "sits near the centre: measured 2026-12-17 up to 0.48 dp off Column.top at 10, 7 and 4.5 mm. "
    "A mean of lines dp/4 apart across the section reads it within 0.04 dp, but at 10 mm in the "
    "straight pipe it reads the flow of the V0 column 8% above h0 (the centreline 4%, the "
    "cross-wave raises the sides) and the match's two corrections in 0.9 s could not bring it "
    "within 5%; not adopted"))
@pytest.mark.parametrize("dp", [0.01, 0.007, 0.0045])
def test_gauge_reads_the_top_of_a_partial_top_row(dp):
    config = load_scene_file("studies/scenes/calibration_helical.toml", {"numerics.dp": dp})
    scene, fluid = config.scene, config.fluid
    D, offset, h = scene.diameter, scene.buffer_offset_dp * dp, config.numerics.coef_h * dp
    centreline = scene.centreline
    s_gauge = -0.3
    probe = SectionProbe(centreline, D, dp, h, [Section(s_gauge, math.nan, "gauge")], fluid.rho0, fluid.tait_b,
                         fluid.gamma, fluid.gravity)
    counts = [len(t) for t in _full_columns(D, dp, offset)]
    rows = max(r for r in range(1, len(counts)) if offset - dp + r * dp <= 0.6 * D)
    errors = []
    for particles in range(counts[rows], counts[rows + 1] + 1, 2):
        column = column_with(D, dp, offset, particles)
        depth = probe.sample(_column_slab(column, centreline, s_gauge, dp, h))["depth"][0]
        errors.append((depth - column.top) / dp)
    assert max(abs(e) for e in errors) < 0.1, f"gauge minus column top [dp]: {np.round(errors, 3)}"
