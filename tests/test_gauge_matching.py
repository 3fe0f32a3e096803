"""The buffer column family and the gauge-depth controller (sphflow.scenes.gauge_matching).

- Columns: each holds exactly the particles asked for, left-right symmetric (sum of eta = 0 to
  round-off, 1e-12 m), inside the circle inset delta_z from the wall; the specific energy falls
  strictly along the supercritical branch (that is how the branch is defined, so the test
  checks the partial rows do not break monotonicity); the V0 column's speed is within one
  2-particle step of V0.
- Controller, against a plant it cannot be tuned to: a frictionless circular channel whose depth
  follows from the column's energy less a head loss that the controller does not know (0.1 m:
  in the straight pipe at dp = 10 mm the 96-particle column, E = 0.390 m, gave a gauge depth of
  0.0915 m, where frictionless flow of the same Q has E = 0.29 m). The controller must match h0 to its
  tolerance in at most its allowed corrections, and wait at least its delay plus its averaging
  window after each change before the next decision. Where the tolerance is finer than the
  lattice's columns, every correction must still move the way the gauge asks, and the
  controller must end on the closer of the two columns that bracket h0.
- Cache keys: the bend does not enter, the spacing and Fr0 do; a damaged cache file reads as absent.
"""

import json
import math

import numpy as np
import pytest

from sphflow.config import NumericsConfig, RunConfig
from sphflow.hydraulics import discharge_from_froude, flow_area, top_width
from sphflow.io.gauge_cache import GaugeCache, inflow_key
from sphflow.scenes import PipeBend
from sphflow.scenes.gauge_matching import (AVERAGING_S, GaugeDepthController, column_with, full_rows_column,
                                           supercritical_counts, uniform_velocity_column)
from sphflow.scenes.pipe_geometry import water_column

D, H0, G = 0.15, 0.09, 9.81
Q = float(discharge_from_froude(2.2797, H0, D, G))


@pytest.mark.parametrize("dp", [0.01, 0.0075])
def test_columns_hold_what_they_say_and_energy_falls_along_the_branch(dp):
    offset = 2 * dp
    counts = supercritical_counts(D, dp, offset, Q, G)
    assert len(counts) > 10
    energies = []
    for n in counts:
        c = column_with(D, dp, offset, n)
        assert len(c.template) == c.particles == n
        assert abs(c.template[:, 0].sum()) < 1e-12
        radius = np.hypot(c.template[:, 0], c.template[:, 1] - 0.5 * D)
        assert radius.max() <= 0.5 * D + 0.5 * dp - offset + 1e-9
        assert c.template[:, 1].min() >= offset - 0.5 * dp - 1e-12
        energies.append(c.energy(Q, dp, G))
    assert np.all(np.diff(energies) < 0.0)
    full = full_rows_column(D, dp, offset, 5)
    assert column_with(D, dp, offset, full.particles).extra == 0


def test_the_first_guess_moves_at_the_uniform_flow_velocity():
    dp = 0.0075
    column = uniform_velocity_column(D, dp, 2 * dp, H0, Q, G)
    uniform = len(water_column(D, dp, H0 + 1e-9 * dp, dp))
    assert abs(column.particles - uniform) <= 1


def supercritical_depth(energy):
    """Depth of frictionless supercritical flow of discharge Q and specific energy ``energy``."""
    def spec(h):
        return h + Q * Q / (2 * G * float(flow_area(h, D)) ** 2)

    def froude2(h):
        return Q * Q * float(top_width(h, D)) / (G * float(flow_area(h, D)) ** 3)

    lo, hi = 1e-4, 0.99 * D
    for _ in range(80):  # critical depth: F = 1
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if froude2(mid) > 1.0 else (lo, mid)
    critical = lo
    lo, hi = 1e-4, critical
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if spec(mid) > energy else (lo, mid)
    return 0.5 * (lo + hi)


class Plant:
    """Stands in for the simulation: the gauge depth answers the column in use, less a loss."""

    LOSS = 0.1

    def __init__(self, dp):
        self.dp = dp
        self.energy = None
        self.time = 0.0
        self.state = None
        self.changes = []

    def replace_column(self, template, rho, velocity, sim):
        n = len(template)
        self.energy = column_with(D, self.dp, 2 * self.dp, n).energy(Q, self.dp, G)
        assert velocity == pytest.approx(Q / (n * self.dp**2))
        self.changes.append(self.time)

    def sample(self, state):
        return {"depth": np.array([supercritical_depth(self.energy - self.LOSS)])}


def make_controller(plant, dp, distance=0.3, slow_speed=1.16, max_corrections=3, t_end=math.inf, tolerance=0.02,
                    settle_time=0.0):
    first = uniform_velocity_column(D, dp, 2 * dp, H0, Q, G)
    plant.energy = first.energy(Q, dp, G)
    return GaugeDepthController(
        plant, plant, first, diameter=D, dp=dp, offset=2 * dp, h0=H0, discharge=Q, gravity=G,
        density_args=(1000.0, 1000.0 * 900 / 7, 7.0, G), distance=distance, slow_speed=slow_speed,
        tolerance=tolerance, max_corrections=max_corrections, t_end=t_end, settle_time=settle_time)


def drive(controller, plant, t_end, dt=1e-3):
    while plant.time < t_end and not controller.done:
        plant.time += dt
        controller(plant, dt)


@pytest.mark.parametrize("dp", [0.01, 0.0075])
def test_controller_matches_h0_through_an_unknown_head_loss(dp):
    plant = Plant(dp)
    controller = make_controller(plant, dp)
    drive(controller, plant, 5.0)
    assert controller.done and controller.matched, controller.record()
    assert abs(supercritical_depth(plant.energy - Plant.LOSS) / H0 - 1.0) <= 0.02
    assert 1 <= controller.corrections <= 3
    decisions = [h["time_s"] for h in controller.history]
    for change in plant.changes:
        later = [t for t in decisions if t > change]
        assert later and later[0] - change >= controller.delay + AVERAGING_S - 2e-3
    json.dumps(controller.record())  # what the run file keeps is plain JSON


@pytest.mark.parametrize("loss", [0.08, 0.12, 0.14])
def test_every_correction_moves_the_way_the_gauge_asks_and_keeps_the_closer_column(loss):
    # A tolerance (0.2%) finer than the columns of the dp = 10 mm lattice are apart, so h0 ends
    # between two columns. Each correction must move towards fewer particles when the gauge is
    # too deep and more when too shallow, even where the capped energy step is finer than one
    # column; and the controller must stop on the closer of the two bracketing columns.
    dp = 0.01
    plant = Plant(dp)
    plant.LOSS = loss
    controller = make_controller(plant, dp, max_corrections=10, tolerance=0.002)
    drive(controller, plant, 30.0)
    assert controller.done and not controller.matched and "between" in controller.outcome, controller.record()
    history = controller.history
    assert len(history) >= 2
    for before, after in zip(history, history[1:]):
        too_deep = before["gauge_depth_m"] > H0
        assert (after["particles_per_slice"] < before["particles_per_slice"]) == too_deep, history
    closest = min(history, key=lambda h: abs(h["gauge_depth_m"] - H0))
    assert controller.column.particles == closest["particles_per_slice"]
    assert supercritical_depth(plant.energy - loss) == pytest.approx(closest["gauge_depth_m"])


def test_controller_says_so_when_it_cannot_match():
    dp = 0.01
    plant = Plant(dp)
    plant.LOSS = 0.2  # no column on the branch can make up for this
    controller = make_controller(plant, dp, max_corrections=2)
    drive(controller, plant, 5.0)
    assert controller.done and not controller.matched and controller.corrections <= 2
    assert controller.record()["outcome"] != "matched"


def test_cache_key_ignores_the_bend_and_keeps_the_inflow(tmp_path):
    def config(**scene):
        return RunConfig(scene=PipeBend(upstream_length=0.6, gauge_distance=0.3, **scene),
                         numerics=NumericsConfig(dp=0.01))

    base = inflow_key(config())
    assert inflow_key(config(deflection_deg=90.0, bend_radius=0.6, downstream_length=0.5)) == base
    assert inflow_key(config(froude=3.0)) != base
    other_dp = RunConfig(scene=PipeBend(upstream_length=0.6, gauge_distance=0.3), numerics=NumericsConfig(dp=0.0075))
    assert inflow_key(other_dp) != base
    cache = GaugeCache(tmp_path)
    assert cache.lookup(base) is None
    cache.store(base, {"particles_per_slice": 96, "matched": True})
    assert cache.lookup(base)["particles_per_slice"] == 96
    cache.path(base).write_text("{not json")
    assert cache.lookup(base) is None


def test_near_critical_inflow_is_not_matched_and_says_why():
    # V - c = 0.2 m/s over 0.25 m: 1.5 s of waiting in a 1.2 s run. The controller must stand
    # down at once (so that steady-state detection is not held) and say why.
    dp = 0.01
    plant = Plant(dp)
    controller = make_controller(plant, dp, distance=0.25, slow_speed=0.2, t_end=1.2)
    assert controller.done and not controller.matched and "not attempted" in controller.record()["outcome"]


def test_no_correction_is_started_that_could_not_settle_before_t_end():
    # The first measurement ends at delay + averaging (0.41 s here); a run of t_end = 1.0 s that
    # needs 0.8 s after a change (carried through the bend, then two steady windows) has no
    # time for one, so the controller keeps the column and says why.
    dp = 0.01
    plant = Plant(dp)
    plant.LOSS = 0.14  # the first column is 23% too deep: a correction would be wanted
    controller = make_controller(plant, dp, t_end=1.0, settle_time=0.8)
    drive(controller, plant, 1.0)
    assert controller.done and not controller.matched and controller.corrections == 0
    assert controller.outcome.startswith("no time left") and plant.changes == []  # the first column stays


@pytest.mark.parametrize("dp", [0.01, 0.0075, 0.0045])
def test_a_partial_top_row_is_spread_over_the_width_not_bunched_at_the_centre(dp):
    """The partial row's points sit evenly across the row in symmetric pairs, so the column's
    top is level on average (a central bunch is a hump that leaves a cross-wave, docs/method.md):
    on each side the chosen points' mean |eta| is within one lattice step of the row's."""
    from sphflow.scenes.gauge_matching import _full_columns, row_top, spread_over_row

    offset = 1.5 * dp
    templates = _full_columns(D, dp, offset)
    rows = max(r for r in range(1, len(templates)) if row_top(dp, offset, r) <= H0)
    below, nxt = templates[rows], templates[rows + 1]
    row = nxt[nxt[:, 1] > below[:, 1].max() + 0.5 * dp]
    for extra in range(2, len(row), 2):
        chosen = spread_over_row(row, extra)
        assert len(chosen) == extra and abs(chosen[:, 0].sum()) < 1e-12
        assert len({tuple(np.round(p / dp, 6)) for p in chosen}) == extra  # distinct lattice points
        assert abs(np.abs(chosen[:, 0]).mean() - np.abs(row[:, 0]).mean()) <= dp + 1e-12
        column = column_with(D, dp, offset, len(below) + extra)
        assert np.array_equal(np.sort(column.template[len(below):], axis=0), np.sort(chosen, axis=0))
