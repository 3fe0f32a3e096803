"""Pipe-bend and straight-pipe scenes: geometry, bad input, particle and mass balance.

Tolerances: wall spacing along and around the pipe within [0.75, 1.3] dp of the nearest
neighbour on the same layer (round() of the particle count per ring and per arc line moves the
spacing by at most dp/2 over a line, far less per gap at these sizes); particle counts and
mass balance exact (integers; mass identical per particle).
"""

import math

import numpy as np
import pytest

from sphflow.api import build_simulation
from sphflow.config import ConfigError, NumericsConfig, RunConfig, TimeConfig, validate
from sphflow.hydraulics import froude_number
from sphflow.scenes import PipeBend, StraightPipe
from sphflow.scenes.pipe_geometry import Centreline
from sphflow.sph.state import BUFFER, FLUID, GONE, WALL

DP = 0.015


def bend_config(**scene):
    base = dict(upstream_length=0.3, downstream_length=0.2, gauge_distance=0.1)
    base.update(scene)
    return RunConfig(scene=PipeBend(**base), numerics=NumericsConfig(dp=DP), time=TimeConfig(t_end=0.1))


def nearest_distances(points):
    out = np.empty(len(points))
    for start in range(0, len(points), 512):
        chunk = points[start:start + 512]
        d2 = ((chunk[:, None, :] - points[None, :, :]) ** 2).sum(axis=2)
        d2[np.arange(len(chunk)), np.arange(start, start + len(chunk))] = np.inf
        out[start:start + 512] = np.sqrt(d2.min(axis=1))
    return out


def test_calibration_discharge_and_froude():
    # Issue check: Q = 22.4 l/s, h0 = 0.09 m, D = 0.15 m -> h0/D = 0.6, Fr0 ~ 2.28.
    assert froude_number(0.0224, 0.09, 0.15) == pytest.approx(2.28, abs=0.005)


def test_centreline_locate_inverts_to_world():
    c = Centreline(0.5, 0.45, math.radians(60.0), 0.4)
    rng = np.random.default_rng(1)
    s = rng.uniform(-0.5, c.s_outflow, 500)
    eta = rng.uniform(-0.07, 0.07, 500)
    zeta = rng.uniform(0.0, 0.15, 500)
    s2, eta2, zeta2 = c.locate(*c.to_world(s, eta, zeta))
    assert np.allclose(s2, s, atol=1e-9) and np.allclose(eta2, eta, atol=1e-9) and np.allclose(zeta2, zeta)


def test_wall_spacing_and_no_fluid_in_wall_band():
    config = bend_config()
    setup = config.scene.build(config)
    st, c, D = setup.state, setup.facts.centreline, config.scene.diameter
    walls = np.stack([st.x, st.y, st.z], axis=1)[st.kind == WALL]
    s, eta, zeta = c.locate(*walls.T)
    radius = np.hypot(eta, zeta - D / 2)
    first = np.isclose(radius, D / 2 + DP / 2, atol=1e-9)
    assert first.sum() > 0 and np.all(np.isclose(radius[~first], D / 2 + 1.5 * DP, atol=1e-9))
    spacing = nearest_distances(walls[first])
    # On a layer every particle has a neighbour at about dp: no gap, no clump, the arc
    # junctions and the inner and outer side included.
    assert spacing.min() > 0.75 * DP and spacing.max() < 1.3 * DP
    inner, outer = eta[first] > 0.05, eta[first] < -0.05
    in_bend = (s[first] > 0) & (s[first] < c.arc_length)
    for side in (inner, outer):
        assert abs(np.median(spacing[side & in_bend]) - DP) < 0.15 * DP
    for kind, gap in ((FLUID, DP), (BUFFER, config.scene.buffer_offset_dp * DP)):
        pts = np.stack([st.x, st.y, st.z], axis=1)[st.kind == kind]
        _, e, z = c.locate(*pts.T)
        # every fluid and buffer particle keeps its gap from the first wall layer
        assert np.all(np.hypot(e, z - D / 2) <= D / 2 + DP / 2 - gap + 1e-9)
        assert np.all(z >= gap - DP / 2 - 1e-9)


@pytest.mark.parametrize("override, parameter", [
    ({"diameter": 0.0}, "scene.diameter"),
    ({"diameter": -0.1}, "scene.diameter"),
    ({"bend_radius": 0.075}, "scene.bend_radius"),
    ({"bend_radius": 0.06}, "scene.bend_radius"),
    ({"deflection_deg": 0.0}, "scene.deflection_deg"),
    ({"deflection_deg": 181.0}, "scene.deflection_deg"),
    ({"h0_over_D": 0.0}, "scene.h0_over_D"),
    ({"h0_over_D": 1.0}, "scene.h0_over_D"),
    ({"froude": 1.0}, "scene.froude"),
    ({"froude": 0.5}, "scene.froude"),
    ({"buffer_offset_dp": -0.5}, "scene.buffer_offset_dp"),
    ({"upstream_length": 0.02}, "scene.upstream_length"),
    ({"downstream_length": 0.02}, "scene.downstream_length"),
    ({"gauge_tolerance": 0.0}, "scene.gauge_tolerance"),
    ({"gauge_tolerance": 0.5}, "scene.gauge_tolerance"),
    ({"gauge_corrections": 0}, "scene.gauge_corrections"),
    ({"match_gauge": "yes"}, "scene.match_gauge"),
    ({"buffer_rows": 40}, "scene.buffer_rows"),
])
def test_bad_input_is_named_before_compute(override, parameter, monkeypatch):
    def no_build(*args, **kwargs):
        raise AssertionError("particles were built for a bad configuration")

    monkeypatch.setattr(PipeBend, "build", no_build)
    with pytest.raises(ConfigError) as err:
        build_simulation(bend_config(**override))
    assert parameter in str(err.value) and "allowed" in str(err.value)


def test_subcritical_froude_message_names_supercritical_flow():
    with pytest.raises(ConfigError, match="supercritical"):
        validate(bend_config(froude=1.0))


@pytest.mark.parametrize("mode", ["recycle", "preload"])
def test_particle_and_mass_balance_is_exact(mode):
    scene = StraightPipe(length=0.3, gauge_distance=0.1, inflow_mode=mode)
    config = RunConfig(scene=scene, numerics=NumericsConfig(dp=DP), time=TimeConfig(t_end=0.06, stop_when_steady=False))
    sim, setup = build_simulation(config)
    inflow, outflow = setup.facts.inflow, setup.facts.outflow
    st = sim.state
    total = st.n_total
    fluid0 = st.count(FLUID)
    walls0 = st.count(WALL)
    mass = st.mass[st.kind != GONE].copy()
    sim.run(0.06)
    kinds = st.kind[: st.n_total]
    fluid = int(np.count_nonzero(kinds == FLUID))
    lost = sim.lost_left_domain + sim.lost_bad_density
    assert inflow.entered > 0 and outflow.left_outflow > 0
    assert fluid == fluid0 + inflow.entered - outflow.left_outflow - lost  # in - out = change
    assert int(np.count_nonzero(kinds == WALL)) == walls0 and st.n_total == total
    # every particle keeps the one mass (a parked GONE slot keeps only its kind and pid)
    assert np.all(st.mass[: st.n_total][kinds != GONE] == mass[0]) and np.all(mass == mass[0])
    if mode == "preload":
        assert int(np.count_nonzero(kinds == GONE)) == outflow.left_outflow + lost


def test_replacing_the_buffer_column_keeps_its_slices_and_leaves_the_fluid_alone():
    # What the gauge-depth match does mid-run: every buffer slice is refilled in place with the
    # new pattern at the new speed, the fluid is not touched, and the balance stays exact.
    from sphflow.scenes.gauge_matching import column_with

    scene = StraightPipe(length=0.3, gauge_distance=0.1, match_gauge=False)
    config = RunConfig(scene=scene, numerics=NumericsConfig(dp=DP), time=TimeConfig(t_end=0.08, stop_when_steady=False))
    sim, setup = build_simulation(config)
    facts = setup.facts
    inflow, outflow = facts.inflow, facts.outflow
    fluid0 = sim.state.count(FLUID)
    sim.run(0.03)
    st = sim.state
    buffer = st.kind[: st.n_total] == BUFFER
    slices = np.unique(np.round(st.x[: st.n_total][buffer], 9))
    fluid = st.kind[: st.n_total] == FLUID
    fluid_before = {k: getattr(st, k)[: st.n_total][fluid].copy() for k in ("pid", "x", "z", "vx", "rho")}
    old = facts.particles_per_buffer_slice
    new = column_with(scene.diameter, DP, scene.buffer_offset_dp * DP, old - 2)
    velocity = facts.discharge / (new.particles * DP * DP)
    inflow.replace_column(new.template, new.density(1000.0, config.fluid.tait_b, 7.0, 9.81), velocity, sim)
    buffer = st.kind[: st.n_total] == BUFFER
    assert np.array_equal(np.unique(np.round(st.x[: st.n_total][buffer], 9)), slices)
    assert np.count_nonzero(buffer) == len(slices) * new.particles
    assert np.all(st.vx[: st.n_total][buffer] == velocity)
    fluid = st.kind[: st.n_total] == FLUID
    for key, values in fluid_before.items():
        assert np.array_equal(getattr(st, key)[: st.n_total][fluid], values)
    sim.run(0.08)
    fluid_now = int(np.count_nonzero(st.kind[: st.n_total] == FLUID))
    lost = sim.lost_left_domain + sim.lost_bad_density
    assert fluid_now == fluid0 + inflow.entered - outflow.left_outflow - lost
