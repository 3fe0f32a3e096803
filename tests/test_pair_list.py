"""The step's pair list (sphflow.sph.pair_list): reusing it for the corrector changes no bit.

The corrector's evaluation runs over the list built at t^n with the skin
s = courant h / c_max u_max. The claim is exact: every pair within 2h at the predicted state is
in that list, in the order a scan of the cells would give, so a run that reuses the list and a
run that lists the pairs afresh (radius 2h, no skin) at the predicted state follow the same
trajectory bit for bit. The negative control: with no skin the reused list misses the pairs
that close in during the predictor's half step, and the trajectories part, so the comparison
can see a skin that is too small.
"""

import math

import numba
import numpy as np
import pytest

from sphflow.api import build_simulation
from sphflow.config import NumericsConfig, RunConfig, TimeConfig, validate
from sphflow.scenes import DamBreak2D, DamBreakObstacle, PipeBend
from sphflow.sph import pair_list
from sphflow.sph import simulation as simulation_module
from sphflow.sph.simulation import Simulation
from sphflow.sph.state import FLUID

STATE = ("x", "y", "z", "vx", "vy", "vz", "rho", "kind", "pid")

PIPE = RunConfig(
    scene=PipeBend(upstream_length=0.3, downstream_length=0.2, gauge_distance=0.1),
    numerics=NumericsConfig(dp=0.015), time=TimeConfig(t_end=0.1, stop_when_steady=False),
)
SCENES = {
    "pipe bend": PIPE,
    "pipe bend, XSPH and tensile correction": RunConfig(
        scene=PIPE.scene, numerics=NumericsConfig(dp=0.015, xsph_epsilon=0.5, tensile_correction=True),
        time=PIPE.time),
    "dam break 2D": RunConfig(scene=DamBreak2D(), numerics=NumericsConfig(dp=0.146 / 20), time=TimeConfig(t_end=0.1)),
    "dam break on an obstacle": RunConfig(scene=DamBreakObstacle(), numerics=NumericsConfig(dp=0.025, alpha=0.1),
                                          time=TimeConfig(t_end=1.0)),
}


def build(config):
    sim, _ = build_simulation(validate(config))
    return sim


def run(sim, steps):
    for _ in range(steps):
        sim.step()
    return {k: getattr(sim.state, k)[: sim.state.n_active].copy() for k in STATE}


def assert_same_bits(a, b):
    for k in STATE:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("scene", list(SCENES))
def test_reusing_the_list_for_the_corrector_changes_no_bit(scene, threads, monkeypatch):
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        reused, fresh = build(SCENES[scene]), build(SCENES[scene])
        moved = []
        original = Simulation._moved_over_predictor
        monkeypatch.setattr(Simulation, "_moved_over_predictor",
                            lambda self, dt: moved.append(original(self, dt)) or moved[-1])
        builds_before = reused.pair_list.builds
        kept = run(reused, 40)
        assert max(moved) > 0.0  # the particles moved (a dam break starts at rest)
        if not reused.xsph:  # without XSPH the skin always holds: one list per step
            assert reused.pair_list.builds - builds_before == 40
        monkeypatch.setattr(pair_list.PairList, "covers", lambda self, moved: False)
        relisted = run(fresh, 40)
        assert fresh.pair_list.builds >= 80
        assert_same_bits(kept, relisted)
        assert np.count_nonzero(kept["kind"] == FLUID) > 0
    finally:
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)


def test_without_the_skin_the_reused_list_misses_pairs(monkeypatch):
    """The negative control: a list of radius 2h at t^n, reused for the corrector, misses the
    pairs that come within 2h during the predictor's half step, which the fresh lists find."""
    config = SCENES["dam break on an obstacle"]
    with_skin, without = build(config), build(config)
    run(with_skin, 40)
    monkeypatch.setattr(Simulation, "list_skin", lambda self: 0.0)
    monkeypatch.setattr(Simulation, "_moved_over_predictor", lambda self, dt: 0.0)
    run(without, 40)
    assert with_skin.pair_interactions > without.pair_interactions
    assert not np.array_equal(with_skin.state.x, without.state.x)


def test_a_move_beyond_the_skin_lists_the_pairs_again(monkeypatch):
    # With XSPH the fluid moves at v + dv_xsph, known only after the list is built: when that
    # move exceeds the skin the corrector's evaluation lists the pairs afresh. Forced here by a
    # skin of a hundredth of the bound: the run still matches the run with fresh lists.
    config = SCENES["pipe bend, XSPH and tensile correction"]
    small, fresh = build(config), build(config)
    bound = Simulation.list_skin
    monkeypatch.setattr(Simulation, "list_skin", lambda self: 0.01 * bound(self))
    builds = small.pair_list.builds
    kept = run(small, 20)
    assert small.pair_list.builds - builds == 40
    monkeypatch.setattr(pair_list.PairList, "covers", lambda self, moved: False)
    assert_same_bits(kept, run(fresh, 20))


def test_regions_too_small_are_grown_until_the_list_is_whole(monkeypatch):
    # A first guess of 1 source per particle and no slack overflows every slab region: the
    # build doubles them until none overflows, and the step is the one with roomy regions.
    roomy, tight = build(PIPE), build(PIPE)
    run(roomy, 5)
    expected = run(roomy, 1)
    run(tight, 5)
    tight.pair_list.layer_listed = None
    monkeypatch.setattr(pair_list, "FIRST_GUESS_PER_PARTICLE", 1)
    monkeypatch.setattr(pair_list, "ROW_SLACK", 1)
    calls = []
    kernel = pair_list.list_sources
    monkeypatch.setattr(pair_list, "list_sources", lambda *a: calls.append(1) or kernel(*a))
    got = run(tight, 1)
    assert len(calls) > 2 * len(tight.slab_schedule)  # it overflowed at least once
    assert_same_bits(expected, got)


def test_the_skin_bounds_the_predictors_move():
    """s = courant h / c_max u_max >= dt u_max for the dt the step then takes (the time step's
    signal speed is at least every fluid particle's sound speed)."""
    sim = build(PIPE)
    run(sim, 20)
    for _ in range(10):
        sim.step()
        moved = sim._moved_over_predictor(sim.last_dt)
        assert math.isfinite(moved) and 0.0 < moved <= sim.pair_list.skin


def test_the_list_is_not_carried_in_a_checkpoint():
    import pickle

    sim = build(PIPE)
    run(sim, 5)
    assert sim.pair_list.sources.nbytes > 0
    loaded = pickle.loads(pickle.dumps(sim))
    assert loaded.pair_list.sources.nbytes == 0 and loaded.pair_list.skin < 0.0
    assert_same_bits(run(sim, 3), run(loaded, 3))


SHEPARD_PIPE = RunConfig(scene=PIPE.scene, numerics=NumericsConfig(dp=0.015, shepard_every=4), time=PIPE.time)


def test_the_shepard_filter_over_the_steps_list_changes_no_bit(monkeypatch):
    """The filter at the end of a step runs over the step's list, built with the whole step's
    skin: the run matches one that lists the pairs afresh for every evaluation and filter, and
    makes no more lists than one per step."""
    reused, fresh = build(SHEPARD_PIPE), build(SHEPARD_PIPE)
    builds = reused.pair_list.builds
    kept = run(reused, 24)
    assert reused.pair_list.builds - builds == 24  # 6 filters, none of them listed afresh
    monkeypatch.setattr(pair_list.PairList, "covers", lambda self, moved: False)
    builds = fresh.pair_list.builds
    assert_same_bits(kept, run(fresh, 24))
    assert fresh.pair_list.builds - builds == 24 * 2 + 6


def test_the_shepard_filter_lists_afresh_when_the_step_moved_beyond_the_skin(monkeypatch):
    # A whole-step skin of a hundredth of the predictor's: the step's move exceeds it, so the
    # filter lists the pairs at t^(n+1) and the run is unchanged. Each of the 6 filter steps
    # makes two more lists: the corrector's (the skin no longer covers its half step) and the
    # filter's.
    expected = run(build(SHEPARD_PIPE), 24)
    monkeypatch.setattr(simulation_module, "WHOLE_STEP_SKIN", 0.01)
    small = build(SHEPARD_PIPE)
    builds = small.pair_list.builds
    assert_same_bits(expected, run(small, 24))
    assert small.pair_list.builds - builds == 24 + 2 * 6


def test_the_filter_checks_the_move_since_the_list(monkeypatch):
    """A list of radius 2h made before a move of a few steps: the filter's check of the move
    (twice the largest displacement since x_n) makes it list the pairs afresh, and the densities
    are those of a fresh list. The negative control: with the check bypassed the filter runs
    over the stale list, misses the pairs that closed in, and the densities differ."""
    config = RunConfig(scene=SCENES["dam break on an obstacle"].scene,
                       numerics=NumericsConfig(dp=0.025, alpha=0.1, shepard_every=0), time=TimeConfig(t_end=1.0))
    sim = build(config)
    run(sim, 60)
    s, n = sim.state, sim.state.n_active
    for a, a_n in ((s.x, s.x_n), (s.y, s.y_n), (s.z, s.z_n)):
        a_n[:n] = a[:n]
    sim._build_pair_list(0.0)
    sim.list_from_step_start = True
    for a, v in ((s.x, s.vx), (s.y, s.vy), (s.z, s.vz)):
        a[:n] += 3.0 * sim.last_dt * v[:n]  # three steps' move, on the same cell sort
    rho = s.rho.copy()

    def filtered(reuse_list):
        s.rho[:] = rho
        sim.apply_shepard_filter(reuse_list=reuse_list)
        return s.rho[:n].copy()

    with monkeypatch.context() as patch:
        patch.setattr(simulation_module, "largest_displacement", lambda *args: 0.0)
        stale = filtered(reuse_list=True)
    checked = filtered(reuse_list=True)
    fresh = filtered(reuse_list=False)
    np.testing.assert_array_equal(checked, fresh)
    assert not np.array_equal(stale, fresh)
    assert not np.array_equal(fresh, rho[:n])


def test_the_parked_slots_floats_are_never_read(monkeypatch):
    """The sort copies only a parked slot's kind and pid (ParticleState.PARKED_KEEPS), leaving its
    other values as the spare buffer held them. A run that copies every carried array's tail
    must follow the same trajectory bit for bit, through inflow slices placed in parked slots:
    any code that read a parked value before writing it would part the two."""
    from sphflow.sph.neighbours import occupied_length
    from sphflow.sph.state import ParticleState

    default, copying = build(PIPE), build(PIPE)
    first_occupied = occupied_length(default.state.kind)
    kept = run(default, 80)
    assert occupied_length(default.state.kind) > first_occupied  # slices went into parked slots
    monkeypatch.setattr(ParticleState, "PARKED_KEEPS", ParticleState.CARRIED + ("cell",))
    assert_same_bits(kept, run(copying, 80))
