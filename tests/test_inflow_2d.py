"""The seed's 2D inflow test (Fig. 5) at a CI-sized spacing.

The seed: with delta_z = dp fluid particles bounce off the wall at the inflow; with
delta_z = 2 dp none do. Measured here at dp = 2.5 mm (the seed's 1 mm runs with
``pytest -m slow``): about 100 particles move upward faster than 0.1 V with delta_z = dp and
about 10 with 2 dp, so the test asks for a factor of 4, and for delta_z = 2 dp fewer than 2%
of the fluid. The downstream depth is asked to stay within 8% of the column depth: the column
falls by delta_z - dp and spreads, and two lattice rows at this spacing are 10% of it.
"""

import numpy as np
import pytest

from sphflow.checks.inflow_2d import run_inflow_2d


@pytest.fixture(scope="module")
def runs():
    return {off: run_inflow_2d(off, dp=0.0025, length=0.2, t_end=0.18) for off in (1.0, 2.0)}


def test_larger_offset_stops_bouncing(runs):
    tight, seed_default = runs[1.0], runs[2.0]
    fluid = seed_default.snapshot["kind"] == 0
    assert tight.mean_bouncing > 4.0 * max(seed_default.mean_bouncing, 1.0)
    assert seed_default.mean_bouncing < 0.02 * np.count_nonzero(fluid)


def test_depth_downstream_stays_near_column_depth(runs):
    res = runs[2.0]
    assert np.all(np.abs(res.mean_depths / res.column_depth - 1.0) < 0.08), res.mean_depths


def test_fluid_keeps_off_the_wall(runs):
    for res in runs.values():
        settled = res.settled()
        assert np.all(res.min_gap_dp[settled] > 0.5)


@pytest.mark.slow
def test_seed_resolution_one_millimetre():
    results = {off: run_inflow_2d(off, dp=0.001, length=0.3, t_end=0.25) for off in (1.0, 1.5, 2.0)}
    assert results[1.0].mean_bouncing > 4.0 * max(results[2.0].mean_bouncing, 1.0)
