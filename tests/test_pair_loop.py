"""The symmetric pair loop against the gather loop it replaces, and its slab plan.

The two loops evaluate the same pair terms in different orders, so their rates may differ only
by floating-point round-off. Tolerance: 1e-10 of the largest magnitude of each rate; summing
~40 terms in another order moves a double by ~1e-15 relative, while a missed or doubled pair,
a sign error on j's share or a race between threads moves it by at least one pair term, which
is ~1e-2 of the largest rate (there are at most ~40 terms per particle). With 2 numba threads
(CI has 2 cores) the test also sees a race if the slab colouring lets two threads write one
particle. The options (Monaghan's tensile correction, XSPH) are compared the same way, the XSPH
corrections with the rates: each is a pair sum like them.
"""

import numba
import numpy as np
import pytest

from sphflow.api import build_simulation
from sphflow.config import FluidConfig, NumericsConfig, RunConfig, TimeConfig, validate
from sphflow.scenes import DamBreak2D, DamBreakObstacle, PipeBend
from sphflow.sph.neighbours import CellGrid
from sphflow.sph.pair_loop import assign_slabs, layer_work, plan_slabs, plan_step
from sphflow.sph.state import BUFFER, FLUID, WALL

RATES = ("ax", "ay", "az", "drho", "dt")
XSPH = ("xsph_dvx", "xsph_dvy", "xsph_dvz")
OPTIONS = {"tensile_correction": True, "xsph_epsilon": 0.5}


def rates_of(sim, loop):
    """One force evaluation's rates and the time step taken from it ("dt": the gather loop's
    per-particle viscous rates against the symmetric loop's own maximum)."""
    sim.pair_loop = loop
    before = sim.pair_interactions
    sim._rates(for_time_step=True)
    n = sim.state.n_active
    keys = RATES[:-1] + (XSPH if sim.xsph else ())
    rates = {k: getattr(sim.state, k)[:n].copy() for k in keys}
    rates["dt"] = np.array([sim._courant_dt()])
    return rates, sim.pair_interactions - before


def compare_loops(sim):
    symmetric, pairs_symmetric = rates_of(sim, "symmetric")
    gather, pairs_gather = rates_of(sim, "gather")
    assert pairs_symmetric == pairs_gather > 0
    for k in gather:
        scale = np.abs(gather[k]).max()
        assert np.abs(symmetric[k] - gather[k]).max() <= 1e-10 * scale, k
    return symmetric


def stepped(config, steps):
    sim, _ = build_simulation(validate(config))
    for _ in range(steps):
        sim.step()
    return sim


@pytest.mark.parametrize("threads", [1, 2])
def test_pipe_bend_fluid_walls_and_buffer(threads):
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    config = RunConfig(
        scene=PipeBend(upstream_length=0.3, downstream_length=0.2, gauge_distance=0.1),
        numerics=NumericsConfig(dp=0.015), time=TimeConfig(t_end=0.1, stop_when_steady=False),
    )
    sim = stepped(config, 30)
    kinds = sim.state.kind[: sim.state.n_active]
    assert {FLUID, WALL, BUFFER} <= set(np.unique(kinds).tolist())
    rates = compare_loops(sim)
    # nothing acts on buffer particles, walls take only the continuity rate
    assert not np.any(rates["ax"][kinds == BUFFER]) and not np.any(rates["drho"][kinds == BUFFER])
    assert not np.any(rates["az"][kinds == WALL]) and np.any(rates["drho"][kinds == WALL])
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)


def test_dam_break_2d():
    sim = stepped(RunConfig(scene=DamBreak2D(), numerics=NumericsConfig(dp=0.146 / 20), time=TimeConfig(t_end=0.1)), 50)
    compare_loops(sim)


def test_obstacle_scene_in_motion():
    config = RunConfig(scene=DamBreakObstacle(), fluid=FluidConfig(),
                       numerics=NumericsConfig(dp=0.025, alpha=0.1), time=TimeConfig(t_end=1.0))
    sim = stepped(config, 40)
    assert sim.grid.axes[2] == 0  # the tank is longest along x: slabs are cut across x
    compare_loops(sim)


@pytest.mark.parametrize("threads", [1, 2])
def test_options_on_pipe_bend_fluid_walls_and_buffer(threads):
    """Tensile correction and XSPH on: the loops still agree, and only fluid takes XSPH."""
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    config = RunConfig(
        scene=PipeBend(upstream_length=0.3, downstream_length=0.2, gauge_distance=0.1),
        numerics=NumericsConfig(dp=0.015, **OPTIONS), time=TimeConfig(t_end=0.1, stop_when_steady=False),
    )
    sim = stepped(config, 30)
    assert sim.tensile and sim.xsph
    kinds = sim.state.kind[: sim.state.n_active]
    assert {FLUID, WALL, BUFFER} <= set(np.unique(kinds).tolist())
    rates = compare_loops(sim)
    assert np.any(rates["xsph_dvx"][kinds == FLUID]) and not np.any(rates["xsph_dvx"][kinds != FLUID])
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)


def test_options_on_dam_break_2d():
    options = dict(OPTIONS, xsph_epsilon=0.3)
    sim = stepped(RunConfig(scene=DamBreak2D(), numerics=NumericsConfig(dp=0.146 / 20, **options),
                            time=TimeConfig(t_end=0.1)), 50)
    compare_loops(sim)


def test_slab_plan_covers_all_layers_with_thick_slabs():
    rng = np.random.default_rng(3)
    for n_layers, reach, threads in [(134, 2, 2), (7, 2, 4), (3, 2, 2), (1, 2, 1), (50, 3, 8)]:
        layer_cells = 6
        ncells = layer_cells * n_layers
        counts = rng.integers(0, 5, 2 * ncells)
        counts[: ncells // 3] = 0  # an empty stretch, as upstream of a dam-break front
        cell_start = np.concatenate([[0], np.cumsum(counts), [counts.sum()]]).astype(np.int32)
        edges = plan_slabs(cell_start, layer_cells, n_layers, reach, threads)
        assert edges[0] == 0 and edges[-1] == n_layers
        thickness = np.diff(edges)
        assert np.all(thickness >= min(reach, n_layers)), (n_layers, reach, edges)


def test_cell_sort_keeps_every_particle_and_orders_by_kind_and_cell():
    # Random particles of every kind, GONE ones scattered among them and parked at the end (as
    # the recycled inflow leaves them): after the sort, each particle is present exactly once
    # (pid is a permutation), moving particles come first and walls next, each in cell order,
    # GONE last; n_active counts the others, and cell_start brackets each key's range. A parked
    # slot (after the last particle that is not GONE) keeps its kind and pid, not its position.
    from sphflow.sph.neighbours import CellGrid, occupied_length, sort_by_cell
    from sphflow.sph.state import GONE, ParticleState

    rng = np.random.default_rng(3)
    n, parked = 3000, 1000
    kind = rng.choice([FLUID, WALL, BUFFER, GONE], size=n + parked, p=[0.4, 0.3, 0.1, 0.2]).astype(np.int8)
    kind[n:] = GONE
    pts = rng.uniform(0.0, 0.3, size=(n + parked, 3))
    state = ParticleState(pts[:, 0], pts[:, 1], pts[:, 2], 0.0, 0.0, 0.0, 1000.0, 1.0, kind)
    grid = CellGrid((0, 0, 0), (0.3, 0.3, 0.3), 0.04, 3, 2)
    before = {int(p): (tuple(pts[p]), int(kind[p])) for p in range(n + parked)}
    used = occupied_length(state.kind)
    sort_by_cell(state, grid)
    assert sorted(state.pid.tolist()) == list(range(n + parked))
    for i, p in enumerate(state.pid):
        assert state.kind[i] == before[int(p)][1]
        assert i >= used or (state.x[i], state.y[i], state.z[i]) == before[int(p)][0]
    keep = int(np.count_nonzero(kind != GONE))
    assert state.n_active == keep and np.all(state.kind[keep:] == GONE) and np.all(state.kind[:keep] != GONE)
    keys = state.cell[:keep]
    assert np.all(np.diff(keys) >= 0)
    walls = state.kind[:keep] == WALL
    assert np.all(keys[walls] >= grid.ncells) and np.all(keys[~walls] < grid.ncells)
    for c in rng.choice(2 * grid.ncells, size=200):
        lo, hi = grid.cell_start[c], grid.cell_start[c + 1]
        assert np.all(state.cell[lo:hi] == c)


@pytest.mark.parametrize("loop", ["symmetric", "gather"])
def test_skipping_wall_rows_far_from_walls_changes_no_rate(loop):
    """Rates with the near-wall skip equal, bit for bit, those with every wall row visited.

    The skipped rows hold no wall particle, so the sums are the same sums in the same order.
    Marking no cell as near walls must change them (walls then act on nothing), or this test
    could not see a cell wrongly skipped.
    """
    config = RunConfig(
        scene=PipeBend(upstream_length=0.3, downstream_length=0.2, gauge_distance=0.1),
        numerics=NumericsConfig(dp=0.015), time=TimeConfig(t_end=0.1, stop_when_steady=False),
    )
    sim = stepped(config, 30)
    grid = sim.grid
    assert 0 < grid.near_walls.sum() < grid.ncells
    skipping, pairs = rates_of(sim, loop)
    computed = grid.near_walls
    try:
        grid.near_walls = np.ones_like(computed)
        visiting, pairs_all = rates_of(sim, loop)
        grid.near_walls = np.zeros_like(computed)
        blind, _ = rates_of(sim, loop)
    finally:
        grid.near_walls = computed
    assert pairs == pairs_all
    for k in RATES:
        np.testing.assert_array_equal(skipping[k], visiting[k], err_msg=k)
    assert not np.array_equal(skipping["drho"], blind["drho"])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_time_step_signal_is_the_largest_over_all_pairs(seed):
    """The symmetric loop's signal speed for dt, gathered per worker without a per-particle
    array, is max over fluid k of c_k + max_j |h v_kj.r_kj / (r_kj^2 + eta^2)| over all pairs
    within 2h (walls and buffer particles as j too), computed here over every pair with numpy;
    round-off allowed for the order of the sums in v_kj.r_kj. The fluid's densities and
    velocities are scattered first (by 3%, so that c_k differs by about 9% between neighbours,
    and by up to 1 m/s in each component), so that the largest pair is a fluid-fluid one (a
    fluid-wall pair is always taken from the fluid's side) and as likely to have its larger c_k
    at the source as at the destination."""
    config = RunConfig(
        scene=PipeBend(upstream_length=0.3, downstream_length=0.2, gauge_distance=0.1),
        numerics=NumericsConfig(dp=0.015), time=TimeConfig(t_end=0.1, stop_when_steady=False),
    )
    sim = stepped(config, 30)
    s, n, h = sim.state, sim.state.n_active, sim.h
    fluid = np.flatnonzero(s.kind[:n] == FLUID)
    rng = np.random.default_rng(seed)
    s.rho[fluid] *= 1.0 + 0.03 * rng.uniform(-1.0, 1.0, len(fluid))
    for v in (s.vx, s.vy, s.vz):
        v[fluid] += rng.uniform(-1.0, 1.0, len(fluid))
    sim.pair_loop = "symmetric"
    sim._rates(for_time_step=True)
    xyz = np.stack([s.x[:n], s.y[:n], s.z[:n]], axis=1)
    vel = np.stack([s.vx[:n], s.vy[:n], s.vz[:n]], axis=1)
    sound = s.sound[:n]
    largest = sound[fluid].max()
    for start in range(0, len(fluid), 512):
        k = fluid[start:start + 512]
        dx = xyz[k, None, :] - xyz[None, :, :]
        r2 = (dx**2).sum(axis=2)
        close = (r2 < 4.0 * h * h) & (r2 >= 1e-12 * h * h)
        mu = h * np.abs(((vel[k, None, :] - vel[None, :, :]) * dx).sum(axis=2)) / (r2 + 0.01 * h * h)
        largest = max(largest, (sound[k, None] + np.where(close, mu, 0.0)).max())
    assert largest > sound[fluid].max()  # the viscous term decides here, not the sound speed alone
    assert abs(sim.signal_speed.max() - largest) <= 1e-13 * largest


def _brute_force_pair_count(sim) -> int:
    """The ordered i-j contributions within 2h that a pair loop reports, counted over all pairs:
    a fluid particle takes every neighbour's, a wall takes those of moving (fluid and buffer)
    neighbours, and a buffer particle takes none (its motion is prescribed)."""
    s, n = sim.state, sim.state.n_active
    xyz = np.stack([s.x[:n], s.y[:n], s.z[:n]], axis=1)
    kind = s.kind[:n]
    count = 0
    support2, tiny2 = (2.0 * sim.h) ** 2, 1e-12 * sim.h**2
    for start in range(0, n, 512):
        block = slice(start, min(start + 512, n))
        r2 = ((xyz[block, None, :] - xyz[None, :, :]) ** 2).sum(axis=2)
        close = (r2 < support2) & (r2 >= tiny2)
        takes = (kind[block, None] == FLUID) | ((kind[block, None] == WALL) & (kind[None, :] != WALL))
        count += int(np.count_nonzero(close & takes))
    return count


@pytest.mark.parametrize("reach", [1, 2])
def test_both_cell_grids_find_every_pair_within_the_support(reach):
    """Cells of side 2h (reach 1, the default) and of side h (reach 2) give the rates of every
    pair within 2h at the sort: the pair count equals a brute-force count over all pairs, and
    the rates agree with the other grid's to round-off (tolerance as in compare_loops)."""
    config = RunConfig(
        scene=PipeBend(upstream_length=0.3, downstream_length=0.2, gauge_distance=0.1),
        numerics=NumericsConfig(dp=0.015), time=TimeConfig(t_end=0.1, stop_when_steady=False),
    )
    sim = stepped(config, 30)
    rates = {}
    for r in (reach, 3 - reach):
        g = sim.grid
        sim.grid = CellGrid(g.lo, g.hi, 2.0 * sim.h, sim.dims, r)
        sim._sort()
        found, pairs = rates_of(sim, "symmetric")
        assert pairs == _brute_force_pair_count(sim), r
        rates[r] = (found, sim.state.pid[: sim.state.n_active].copy())
    (first, pid_a), (second, pid_b) = rates[reach], rates[3 - reach]
    order_a, order_b = np.argsort(pid_a), np.argsort(pid_b)
    for k in first:
        a, b = (first[k], second[k]) if k == "dt" else (first[k][order_a], second[k][order_b])
        assert np.abs(a - b).max() <= 1e-10 * np.abs(a).max(), k


def test_slab_assignment_takes_each_slab_once_and_balances_the_threads():
    # Each colour's slabs go to the workers exactly once; LPT leaves the workers' loads at most
    # one slab apart. The profile of the bench at 0.2 s (docs/performance.md: slab costs falling
    # from the dense end of the tank to nothing) is the case the contiguous split numba makes of
    # a prange got wrong: one thread had 5.7x the other's work.
    rng = np.random.default_rng(5)
    bench_like = np.array([1.91, 1.81, 1.91, 1.99, 1.90, 1.81, 1.62, 1.75, 1.69, 1.41, 0.99, 0.79, 0.57, 0.24,
                           0.02, 0.0, 0.0])
    for slab_work, threads in [(bench_like, 2), (rng.random(40), 2), (rng.random(40), 3), (rng.random(9), 8),
                               (np.ones(1), 2), (rng.random(2), 1)]:
        edges = np.arange(len(slab_work) + 1)  # one layer per slab: the work per layer is the slab's
        schedule = assign_slabs(edges, slab_work, threads)
        for colour, (starts, order) in enumerate(schedule):
            assert len(starts) == threads + 1 and starts[0] == 0 and starts[-1] == len(order)
            assert sorted(order.tolist()) == list(range(colour, len(slab_work), 2))
            loads = np.array([slab_work[order[starts[w]:starts[w + 1]]].sum() for w in range(threads)])
            if len(order):
                assert loads.max() - loads.min() <= slab_work[order].max() + 1e-12
    starts, order = assign_slabs(np.arange(len(bench_like) + 1), bench_like, 2)[0]
    loads = [bench_like[order[starts[w]:starts[w + 1]]].sum() for w in range(2)]
    assert max(loads) / min(loads) < 1.1


def test_the_steps_compiled_plan_is_the_plan_of_the_three_functions():
    # Simulation._sort takes its plan from plan_step, one compiled call; it must give the edges
    # and schedules of layer_work, plan_slabs and assign_slabs exactly, with and without pair
    # counts, empty stretches and layers, and thread counts that leave workers idle.
    rng = np.random.default_rng(11)
    for case in range(300):
        n_layers = int(rng.integers(1, 160))
        layer_cells = int(rng.integers(1, 9))
        reach, threads = int(rng.integers(1, 3)), int(rng.integers(1, 5))
        counts = rng.integers(0, 4, 2 * layer_cells * n_layers) * (rng.random(2 * layer_cells * n_layers) < 0.6)
        if case % 3 == 0:
            counts[: len(counts) // 3] = 0
        cell_start = np.concatenate([[0], np.cumsum(counts), [counts.sum()]]).astype(np.int32)
        pairs = rng.integers(0, 500, n_layers) if case % 2 else np.zeros(n_layers, dtype=np.int64)
        work = layer_work(cell_start, layer_cells, n_layers, pairs)
        edges = plan_slabs(cell_start, layer_cells, n_layers, reach, threads, work)
        schedule = assign_slabs(edges, work, threads)
        got_edges, *got = plan_step(cell_start, layer_cells, n_layers, pairs, reach, threads)
        np.testing.assert_array_equal(got_edges, edges)
        for expected, actual in zip([a for colour in schedule for a in colour], got):
            np.testing.assert_array_equal(actual, expected)


def test_the_loop_counts_each_layers_pairs_for_the_next_plan():
    # The per-layer counts the plan balances by add up to the pairs the loop reports, and fall
    # in the layers that hold moving particles.
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    config = RunConfig(
        scene=PipeBend(upstream_length=0.3, downstream_length=0.2, gauge_distance=0.1),
        numerics=NumericsConfig(dp=0.015), time=TimeConfig(t_end=0.1, stop_when_steady=False),
    )
    sim = stepped(config, 5)
    before = sim.pair_interactions
    sim._rates()
    assert sim.layer_pairs.sum() == sim.pair_interactions - before > 0
    g = sim.grid
    moving = np.diff(g.cell_start[np.arange(g.n2 + 1) * g.n0 * g.n1])
    assert np.all(sim.layer_pairs[moving == 0] == 0)
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
