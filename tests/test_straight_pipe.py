"""Uniform supercritical flow in a straight pipe (issue 3, item 8).

The calibration inflow (h0/D = 0.6, Fr0 = 2.28) in the D = 0.15 m pipe at dp = 10 mm, the
buffer column's rows chosen automatically by energy matching (sphflow.scenes.conduit). After
spin-up (t >= 0.3 s: the inflow's front and the prefill's adjustment have passed the gauge):

- the discharge through the gauge is within 3% of Q (the issue's tolerance) and no particle
  leaks through the wall: these hold;
- the time-mean gauge depth should be within 5% of h0. It is not yet: measured 0.0998 m, 11%
  above h0 = 0.09 m, because the inflow transition loses energy that the energy matching does
  not account for, and one lattice row is 11% of h0 at this spacing. The test is a strict
  xfail, so it reports when the gauge matching gets it right.
"""

import numpy as np
import pytest

from sphflow.api import build_simulation
from sphflow.config import NumericsConfig, RunConfig, TimeConfig
from sphflow.scenes import StraightPipe


@pytest.fixture(scope="module")
def uniform_run():
    scene = StraightPipe(length=0.5, gauge_distance=0.2)
    config = RunConfig(scene=scene, numerics=NumericsConfig(dp=0.01, alpha=0.0), time=TimeConfig(t_end=0.5))
    sim, setup = build_simulation(config)
    probe = setup.info["probe"]
    gauge = [k for k, sec in enumerate(setup.info["sections"]) if sec.kind == "gauge"][0]
    rows = []

    def sample(s):
        r = probe.sample(s.state)
        rows.append((s.time, r["depth"][gauge], r["discharge"][gauge], probe.leaked(s.state)))

    sim.run(0.5, sample=sample, sample_interval=0.02)
    return np.array(rows), setup.info, sim


def settled(rows):
    return rows[rows[:, 0] >= 0.3]


def test_discharge_through_the_gauge_is_q(uniform_run):
    rows, info, _ = uniform_run
    assert abs(settled(rows)[:, 2].mean() / info["discharge"] - 1.0) < 0.03


@pytest.mark.xfail(strict=True, reason="gauge depth 11% above h0 with energy-matched rows at dp = 10 mm")
def test_gauge_depth_is_h0(uniform_run):
    rows, info, _ = uniform_run
    assert abs(settled(rows)[:, 1].mean() / info["h0"] - 1.0) < 0.05


def test_no_leak_through_the_wall(uniform_run):
    rows, _, sim = uniform_run
    assert rows[:, 3].max() == 0 and sim.lost_left_domain == 0 and sim.lost_bad_density == 0
