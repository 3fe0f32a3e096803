"""The pair list's row scan by blocks of eight (sphflow.sph.block_scan) against numpy.

Reference: for a row [j_first, j_end) the kept sources are the j with
((x_i - x_j)^2 + (y_i - y_j)^2) + (z_i - z_j)^2 < radius^2, in increasing j, each operation
rounded as numpy rounds it (no fused multiply-add), which is how the block computes them:
the lists must be equal, not merely close. Rows of every length from 0 to 3 blocks and more,
starting anywhere, including rows that end at the arrays' end (where the block would read past
it and the scan goes one by one), and values past the row's end that would be kept if the
mask let them through.
"""

import numpy as np
import pytest
from numba import njit

from sphflow.sph.block_scan import LANE_TABLE, LANES, scan_row

SENTINEL = -7


@njit(cache=True)
def scan(j_first, j_end, x_i, y_i, z_i, x, y, z, radius2, sources, cursor):
    return scan_row(j_first, j_end, x_i, y_i, z_i, x, y, z, radius2, sources, np.uint64(cursor))


def expected(j_first, j_end, centre, xyz, radius2):
    j = np.arange(j_first, j_end)
    d = [centre[k] - xyz[k][j] for k in range(3)]
    r2 = (d[0] * d[0] + d[1] * d[1]) + d[2] * d[2]
    return j[r2 < radius2]


def test_the_lane_table_lists_each_masks_lanes_in_order():
    table = LANE_TABLE.reshape(1 << LANES, LANES)
    for mask in (0, 1, 0b10000000, 0b10110010, 255):
        lanes = [lane for lane in range(LANES) if mask >> lane & 1]
        assert list(table[mask, : len(lanes)]) == lanes


@pytest.mark.parametrize("seed", range(4))
def test_the_block_scan_keeps_what_numpy_keeps_in_order(seed):
    rng = np.random.default_rng(seed)
    n = 203  # not a multiple of LANES: rows ending at the arrays' end take the one-by-one path
    xyz = [rng.uniform(0.0, 1.0, n) for _ in range(3)]
    sources = np.full(n + 4 * LANES, SENTINEL, dtype=np.int32)
    rows = [(a, a + length) for length in range(0, 3 * LANES + 2) for a in (0, 5, n - length)]
    rows += [(int(a), int(a + length)) for a, length in zip(rng.integers(0, n - 40, 50), rng.integers(0, 40, 50))]
    for j_first, j_end in rows:
        centre = rng.uniform(0.0, 1.0, 3)
        radius2 = float(rng.uniform(0.05, 0.6)) ** 2
        start = int(rng.integers(0, 3 * LANES))
        sources[:] = SENTINEL
        cursor = scan(j_first, j_end, *centre, *xyz, radius2, sources, start)
        want = expected(j_first, j_end, centre, xyz, radius2)
        assert cursor - start == len(want), (j_first, j_end)
        np.testing.assert_array_equal(sources[start:cursor], want)
        # at most a block's worth beyond the candidates is written, never before the cursor
        assert np.all(sources[:start] == SENTINEL)
        assert np.all(sources[start + (j_end - j_first) + LANES:] == SENTINEL)


def test_lanes_past_the_rows_end_are_masked_whatever_they_hold():
    n = 64
    x, y, z = np.zeros(n), np.zeros(n), np.zeros(n)  # every particle at the destination
    x[10:] = np.nan  # and parked slots past the row hold anything
    sources = np.full(n + LANES, SENTINEL, dtype=np.int32)
    for j_end in range(3, 11):
        cursor = scan(3, j_end, 0.0, 0.0, 0.0, x, y, z, 1.0, sources, 0)
        np.testing.assert_array_equal(sources[:cursor], np.arange(3, j_end))
    z[:] = 2.0  # and none within the radius: none kept
    assert scan(0, n, 0.0, 0.0, 0.0, x, y, z, 1.0, sources, 0) == 0
