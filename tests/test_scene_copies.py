"""DamBreakObstacle(copies=K), the scaling benchmark's scene: K independent copies of the tank.

Exact checks (counts and geometry, no tolerance): K times the particles of every kind, each
copy the first one shifted along x, and no particle of one tank within the kernel support 2h
of another tank's, so that the copies cannot interact.
"""

import numpy as np
import pytest

from sphflow.config import ConfigError, NumericsConfig, RunConfig, validate
from sphflow.scenes import DamBreakObstacle
from sphflow.sph.neighbours import CELLS_PER_SUPPORT, CellGrid
from sphflow.sph.state import FLUID, WALL


def build(copies, dp=0.05):
    config = validate(RunConfig(scene=DamBreakObstacle(copies=copies), numerics=NumericsConfig(dp=dp)))
    return config, config.scene.build(config)


def test_k_copies_are_k_shifted_tanks_that_cannot_see_each_other():
    _, one = build(1)
    config, three = build(3)
    s1, s3 = one.state, three.state
    for kind in (FLUID, WALL):
        assert np.count_nonzero(s3.kind[: s3.n_active] == kind) == 3 * np.count_nonzero(s1.kind[: s1.n_active] == kind)
    assert three.facts.fluid_particles == 3 * one.facts.fluid_particles
    xyz3 = np.stack([s3.x[: s3.n_active], s3.y[: s3.n_active], s3.z[: s3.n_active]], axis=1)
    x1 = s1.x[: s1.n_active]
    span = x1.max() - x1.min()
    pitch = span + config.numerics.dp + 2.0 * config.numerics.h
    # copy k spans [k pitch, k pitch + span] from the first copy's lowest x; cut in the gaps' middles
    copy = np.floor((xyz3[:, 0] - x1.min() + 0.5 * (pitch - span)) / pitch).astype(int)
    assert sorted(set(copy)) == [0, 1, 2]
    xyz1 = np.stack([x1, s1.y[: s1.n_active], s1.z[: s1.n_active]], axis=1)
    def in_order(points):  # sorted on keys rounded to 1 nm, so that round-off cannot swap neighbours
        return points[np.lexsort(np.round(points, 9).T)]

    for k in range(3):
        shifted = xyz3[copy == k] - [k * pitch, 0.0, 0.0]
        assert np.allclose(in_order(shifted), in_order(xyz1), rtol=0, atol=1e-12)
    gap = xyz3[copy == 1][:, 0].min() - xyz3[copy == 0][:, 0].max()
    assert gap > 2.0 * config.numerics.h
    assert three.domain_hi[0] > xyz3[:, 0].max() and three.domain_lo[0] < xyz3[:, 0].min()


def test_k_copies_keep_the_grid_orientation_of_one():
    """Layers stay across x, so the scaling benchmark compares sizes, not orientations."""
    def axes(setup, h):
        return CellGrid(setup.domain_lo, setup.domain_hi, 2.0 * h, 3, CELLS_PER_SUPPORT).axes  # as Simulation does

    config, eight = build(8)
    _, one = build(1)
    assert axes(eight, config.numerics.h)[2] == axes(one, config.numerics.h)[2] == 0


@pytest.mark.parametrize("bad", [0, -2, 1.5, True])
def test_copies_must_be_a_positive_integer(bad):
    with pytest.raises(ConfigError, match=f"scene.copies = {bad!r} is out of range: allowed an integer >= 1"):
        validate(RunConfig(scene=DamBreakObstacle(copies=bad)))
