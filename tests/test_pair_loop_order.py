"""The symmetric pair loop does not depend on how the particles lie in memory, its slabs are
race-free with walls written from the moving side, the kernels' selects are the piecewise
formulas bit for bit, and the step's phase profile accounts for the step.

Order independence: the same particles stored in another order (here a random permutation
before the cell sort, so that the particles of each cell end up in another order and the
pairs are summed in another order) must give every particle the same rates up to the
round-off of summing its ~40 pair terms in another order, 1e-12 of each rate's largest
magnitude (a double sum of 40 terms moves by ~1e-15 relative); a pair missed or taken twice
moves a rate by one pair term, ~1e-2 of the largest. The pair count must be the same exactly.
"""

import pickle
import types

import numba
import numpy as np
import pytest

from sphflow.api import build_simulation
from sphflow.checks.bench import checkpoint_simulation
from sphflow.config import FluidConfig, NumericsConfig, RunConfig, TimeConfig, validate
from sphflow.scenes import DamBreakObstacle, PipeBend
from sphflow.sph.kernels import grad_factor, kernel_sigma, kernel_value
from sphflow.sph.pair_loop import plan_slabs

RATES = ("ax", "ay", "az", "drho")


def stepped(config, steps):
    sim, _ = build_simulation(validate(config))
    for _ in range(steps):
        sim.step()
    return sim


def rates_by_pid(sim):
    """Every active particle's rates from one force evaluation, indexed by particle id, and the
    time step taken from it ("dt")."""
    before = sim.pair_interactions
    sim._rates(for_time_step=True)
    s = sim.state
    n = s.n_active
    out = {}
    for k in RATES:
        a = np.full(s.n_total, np.nan)
        a[s.pid[:n]] = getattr(s, k)[:n]
        out[k] = a
    out["dt"] = np.array([sim._courant_dt()])
    return out, sim.pair_interactions - before


def shuffle_active(sim, seed):
    """Store the active particles in a random order, then sort them by cell again."""
    s = sim.state
    n = s.n_active
    perm = np.random.default_rng(seed).permutation(n)
    for name in s.CARRIED:
        a = getattr(s, name)
        a[:n] = a[:n][perm]
    sim._sort()


@pytest.mark.parametrize("threads", [1, 2])
def test_rates_do_not_depend_on_the_particle_order(threads):
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    config = RunConfig(
        scene=PipeBend(upstream_length=0.3, downstream_length=0.2, gauge_distance=0.1),
        numerics=NumericsConfig(dp=0.015), time=TimeConfig(t_end=0.1, stop_when_steady=False),
    )
    sim = stepped(config, 20)
    sim._sort()  # cells of the present positions, as after each shuffle (the step sorts at t^n)
    reference, pairs = rates_by_pid(sim)
    for seed in (1, 2):
        shuffle_active(sim, seed)
        rates, pairs_shuffled = rates_by_pid(sim)
        assert pairs_shuffled == pairs > 0
        for k in RATES + ("dt",):
            active = ~np.isnan(reference[k])
            scale = np.abs(reference[k][active]).max()
            assert np.abs(rates[k][active] - reference[k][active]).max() <= 1e-12 * scale, (k, seed)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)


def test_slabs_of_one_colour_never_write_the_same_layer():
    # A destination writes to layers within +-reach of its own (walls behind it, moving
    # sources ahead), so two slabs that run at once must be 2 reach layers apart or more.
    rng = np.random.default_rng(5)
    for n_layers, reach, threads in [(134, 2, 2), (236, 2, 2), (7, 2, 4), (9, 2, 2), (50, 3, 8), (3, 2, 2)]:
        layer_cells = 6
        ncells = layer_cells * n_layers
        counts = rng.integers(0, 5, 2 * ncells)
        counts[: ncells // 3] = 0
        cell_start = np.concatenate([[0], np.cumsum(counts), [counts.sum()]]).astype(np.int32)
        edges = plan_slabs(cell_start, layer_cells, n_layers, reach, threads)
        assert edges[0] == 0 and edges[-1] == n_layers
        assert np.all(np.diff(edges) >= min(2 * reach, n_layers)), (n_layers, reach, edges)
        for colour in (0, 1):
            written = [set(range(max(edges[k] - reach, 0), min(edges[k + 1] + reach, n_layers)))
                       for k in range(colour, len(edges) - 1, 2)]
            for a in range(len(written)):
                for b in range(a + 1, len(written)):
                    assert not written[a] & written[b], (n_layers, reach, edges, colour)


def piecewise_w(r, h, sigma):
    q = r * (1.0 / h)
    if q < 1.0:
        return sigma * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
    if q < 2.0:
        t = 2.0 - q
        return 0.25 * sigma * t * t * t
    return 0.0


def piecewise_f(r, h, sigma):
    inv_h = 1.0 / h
    q = r * inv_h
    if q < 1.0:
        return sigma * inv_h * inv_h * (-3.0 + 2.25 * q)
    if q < 2.0:
        t = 2.0 - q
        return -0.75 * sigma * t * t * inv_h / r
    return 0.0


def test_kernel_selects_are_the_piecewise_formulas_bit_for_bit():
    h = 0.0125
    sigma = kernel_sigma(h, 3)
    rng = np.random.default_rng(7)
    radii = np.concatenate([rng.uniform(1e-6, 2.5, 2000), [1.0, 2.0, np.nextafter(1.0, 0), np.nextafter(2.0, 0)]]) * h
    for r in radii:
        r = float(r)
        assert kernel_value(r, 1.0 / h, sigma) == piecewise_w(r, h, sigma), r
        assert grad_factor(r, 1.0 / h, sigma) == piecewise_f(r, h, sigma), r
    assert kernel_value(2.0 * h, 1.0 / h, sigma) == 0.0 and grad_factor(2.0 * h, 1.0 / h, sigma) == 0.0


def small_obstacle_sim():
    config = RunConfig(scene=DamBreakObstacle(), fluid=FluidConfig(),
                       numerics=NumericsConfig(dp=0.05, alpha=0.1), time=TimeConfig(t_end=1.0))
    return stepped(config, 3)


def test_phase_profile_accounts_for_the_steps():
    sim = small_obstacle_sim()
    sim.phase_seconds = {}
    wall = sim.wall_seconds
    for _ in range(4):
        sim.step()
    phases, wall = sim.phase_seconds, sim.wall_seconds - wall
    assert {"sort: cell keys", "sort: counting sort", "sort: reorder arrays", "pair loop", "integration",
            "equation of state", "rates: clear and finish", "remove lost fluid"} <= set(phases)
    # the laps tile the step: their sum is the step's own clock, less only the last few lines
    assert 0.9 * wall <= sum(phases.values()) <= wall
    sim.phase_seconds = None
    sim.step()  # profiling off again: nothing recorded
    assert sum(phases.values()) <= wall


def test_bench_reads_the_simulation_of_a_checkpoint_whose_classes_are_gone(tmp_path):
    # A checkpoint of an older version names run-state classes since renamed (the first
    # developed pipe-bend checkpoint held a sphflow.runner.RunState); the bench needs only the
    # simulation inside. The stand-in here: a SimpleNamespace whose module name is changed in
    # the pickle to one that does not exist.
    sim = small_obstacle_sim()
    blob = pickle.dumps(types.SimpleNamespace(sim=sim), protocol=pickle.HIGHEST_PROTOCOL)
    assert blob.count(b"types") == 1
    path = tmp_path / "old.checkpoint"
    with open(path, "wb") as out:
        pickle.dump({"run_id": "abc", "format": 1}, out)
        out.write(blob.replace(b"types", b"gone_"))
    loaded, info = checkpoint_simulation(path)
    assert loaded.steps == sim.steps and np.array_equal(loaded.state.x, sim.state.x)
    assert info["settled_s"] == sim.time and "abc" in info["scene"]


def test_alpha_zero_compiled_out_changes_no_bit():
    # Simulation passes alpha = 0 as None, which compiles the viscous term out of the pair loop.
    from sphflow.sph.pair_loop import clear_rates, symmetric_rates

    config = RunConfig(
        scene=PipeBend(upstream_length=0.3, downstream_length=0.2, gauge_distance=0.1),
        numerics=NumericsConfig(dp=0.015), time=TimeConfig(t_end=0.1, stop_when_steady=False),
    )
    sim = stepped(config, 10)
    s, g = sim.state, sim.grid
    a = g.in_grid_order((s.ax, s.ay, s.az))
    sim._rates()  # the EOS terms and a pair list of radius 2h at this state
    listed = sim.pair_list
    results = []
    for alpha in (0.0, None):
        clear_rates(s.n_active, *a, s.drho)
        signal = np.zeros(numba.get_num_threads())
        pairs = sum(symmetric_rates(
            sim.slabs, *workers, *g.in_grid_order((s.x, s.y, s.z)), *g.in_grid_order((s.vx, s.vy, s.vz)), s.rho,
            s.mass, s.kind, s.p_over_rho2, s.sound, g.cell_start, g.n0 * g.n1, listed.slab_first, listed.sources,
            listed.ends, sim.h, sim.sigma, alpha, *a, s.drho, signal, np.zeros(g.n2, dtype=np.int64), None, 0.0,
            None, None, None) for workers in sim.slab_schedule)
        results.append((pairs, np.concatenate([x[: s.n_active].copy() for x in (*a, s.drho, signal)])))
    assert results[0][0] == results[1][0] > 0
    assert np.array_equal(results[0][1], results[1][1])
