"""The cell sort against an independent numpy reference (a stable argsort of the same keys).

The sort is exact integer work, so every check is exact: the order of the particles, the
cell table, the data that travels with each particle, and the parked tail left untouched.
"""

import numpy as np
import pytest

from sphflow.sph.neighbours import CellGrid, cells_near_walls, sort_by_cell
from sphflow.sph.state import BUFFER, FLUID, GONE, WALL, ParticleState


def random_state(n_used=3000, n_parked=500, seed=1):
    """Particles of every kind scattered over a box, then a parked tail of GONE slots."""
    rng = np.random.default_rng(seed)
    n = n_used + n_parked
    xyz = rng.uniform([0.0, 0.0, 0.0], [0.5, 0.2, 0.3], size=(n, 3))
    kind = rng.choice(np.array([FLUID, WALL, BUFFER, GONE], dtype=np.int8), size=n, p=[0.6, 0.25, 0.1, 0.05])
    kind[n_used:] = GONE
    v = rng.normal(size=(n, 3))
    state = ParticleState(*xyz.T, *v.T, rho=rng.uniform(990, 1010, n), mass=rng.uniform(0.1, 0.2, n), kind=kind)
    return state


def reference_keys(state, grid):
    """The sort key of the neighbours module's docstring, computed with numpy in world order."""
    xyz = np.stack([state.x, state.y, state.z], axis=1)[:, list(grid.axes)]
    idx = np.clip(((xyz - grid.lo_grid) / grid.cell_size).astype(np.int64), 0,
                  np.array([grid.n0, grid.n1, grid.n2]) - 1)
    cell = idx[:, 0] + grid.n0 * (idx[:, 1] + grid.n1 * idx[:, 2])
    key = np.where(state.kind == WALL, grid.ncells + cell, cell)
    return np.where(state.kind == GONE, 2 * grid.ncells, key)


@pytest.fixture
def sorted_case():
    state = random_state()
    grid = CellGrid((0.0, 0.0, 0.0), (0.5, 0.2, 0.3), support=0.02, dims=3, reach=2)
    before = {name: getattr(state, name).copy() for name in state.CARRIED}
    keys = reference_keys(state, grid)
    n_used = int(np.flatnonzero(state.kind != GONE)[-1]) + 1
    sort_by_cell(state, grid)
    return state, grid, before, keys, n_used


def test_order_is_the_stable_argsort_of_the_keys(sorted_case):
    state, grid, before, keys, n_used = sorted_case
    expected = np.argsort(keys[:n_used], kind="stable")
    np.testing.assert_array_equal(state.pid[:n_used], before["pid"][expected])
    np.testing.assert_array_equal(state.cell[:n_used], keys[:n_used][expected])


def test_every_carried_array_travels_with_its_particle(sorted_case):
    state, grid, before, keys, n_used = sorted_case
    moved_from = state.pid[:n_used]  # pid was arange, so it is the old slot
    for name, old in before.items():
        np.testing.assert_array_equal(getattr(state, name)[:n_used], old[moved_from], err_msg=name)


def test_parked_tail_keeps_its_kind_and_pid(sorted_case):
    """The slots after the last particle that is not GONE keep what ParticleState.PARKED_KEEPS
    names (the rest of a parked slot is undefined: the sort does not copy it)."""
    state, grid, before, keys, n_used = sorted_case
    assert n_used < state.n_total
    assert set(state.PARKED_KEEPS) == {"kind", "pid"}
    for name in state.PARKED_KEEPS:
        np.testing.assert_array_equal(getattr(state, name)[n_used:], before[name][n_used:], err_msg=name)


def test_cell_table_gives_each_key_its_range(sorted_case):
    state, grid, before, keys, n_used = sorted_case
    counts = np.bincount(keys[:n_used], minlength=2 * grid.ncells + 1)
    np.testing.assert_array_equal(np.diff(grid.cell_start), counts)
    assert grid.cell_start[0] == 0
    assert state.n_active == np.count_nonzero(before["kind"] != GONE)
    assert np.all(state.kind[: state.n_active] != GONE)


def test_spare_buffers_never_alias_a_carried_array(sorted_case):
    state = sorted_case[0]
    arrays = [getattr(state, name) for name in state.CARRIED + ("cell", "scratch", "scratch_i8", "scratch_i32")]
    for a in arrays:
        assert sum(np.shares_memory(a, b) for b in arrays) == 1


def test_sorting_sorted_particles_changes_nothing(sorted_case):
    state, grid, *_ = sorted_case
    again = {name: getattr(state, name).copy() for name in state.CARRIED}
    table = grid.cell_start.copy()
    sort_by_cell(state, grid)
    np.testing.assert_array_equal(state.order[: state.n_active], np.arange(state.n_active))
    # every entry but the last, which counts the gone particles taking part (none now)
    np.testing.assert_array_equal(grid.cell_start[:-1], table[:-1])
    assert grid.cell_start[-1] == state.n_active
    n = state.n_active  # no GONE particle takes part now; the parked slots keep PARKED_KEEPS
    for name, old in again.items():
        keep = slice(None) if name in state.PARKED_KEEPS else slice(0, n)
        np.testing.assert_array_equal(getattr(state, name)[keep], old[keep], err_msg=name)


@pytest.mark.parametrize("reach", [1, 2])
def test_cells_near_walls_against_brute_force(reach):
    """Every cell within +-reach cells on each axis of a wall cell, and no other."""
    rng = np.random.default_rng(reach)
    n0, n1, n2 = 7, 5, 6
    ncells = n0 * n1 * n2
    wall_counts = np.where(rng.random(ncells) < 0.05, rng.integers(1, 4, ncells), 0)
    moving_counts = rng.integers(0, 3, ncells)
    cell_start = np.concatenate([[0], np.cumsum(np.concatenate([moving_counts, wall_counts])), [0]])
    cell_start[-1] = cell_start[-2]
    near = cells_near_walls(cell_start.astype(np.int32), n0, n1, n2, reach)
    c2, c1, c0 = np.unravel_index(np.arange(ncells), (n2, n1, n0))
    walls = np.flatnonzero(wall_counts)
    expected = np.zeros(ncells, dtype=np.int8)
    for w in walls:
        close = (abs(c0 - c0[w]) <= reach) & (abs(c1 - c1[w]) <= reach) & (abs(c2 - c2[w]) <= reach)
        expected[close] = 1
    assert 0 < expected.sum() < ncells
    np.testing.assert_array_equal(near, expected)
