"""Uniform supercritical flow in a straight pipe (issue 3, item 8).

The calibration inflow (h0/D = 0.6, Fr0 = 2.28) in the D = 0.15 m pipe at dp = 10 mm, with
the gauge-depth match on (sphflow.scenes.gauge_matching). Once the match has settled (from its
last change of the column plus the controller's own delay, the travel time of the slow
characteristic to the gauge), the issue's tolerances apply:

- the time-mean gauge depth is within 5% of h0 (the controller aims at 2%; the rest is the
  sampling noise of a depth that swings by about +-2% over 0.1 s at this spacing);
- the discharge through the gauge is within 3% of Q;
- no particle leaks through the wall, and none is lost from the domain or for bad density.
The controller's own 2% target is not asserted: its reading has a standard deviation of 1-1.5%
of h0 at this spacing, so whether the last reading falls inside 2% is round-off-sensitive. The
settled flow is what the issue bounds. Measured (2 cores, ba1ae51): the first column gave
0.0922 m, one correction 0.0910 m (matched, h0 = 0.09 m); the settled mean depth is 1.9% above
h0 and the discharge 1.0% above Q. With the pair loop's sums taken in another order (53a3a9a,
reverted; the same sums to 1e-16) the last reading was 0.0919 m, 2.15%, too late for a second
correction, and the settled flow +1.5% and +0.5%.
"""

import numpy as np
import pytest

from sphflow.api import build_simulation
from sphflow.config import NumericsConfig, RunConfig, TimeConfig
from sphflow.scenes import StraightPipe

DP = 0.01


@pytest.fixture(scope="module")
def uniform_run():
    scene = StraightPipe(length=0.5, gauge_distance=0.2)
    # A fixed-length run (this test steps it to t_end itself and checks the settled part), so the
    # controller may correct until late in it.
    config = RunConfig(scene=scene, numerics=NumericsConfig(dp=DP, alpha=0.0),
                       time=TimeConfig(t_end=0.9, stop_when_steady=False))
    sim, setup = build_simulation(config)
    probe = setup.facts.probe
    gauge = [k for k, sec in enumerate(setup.facts.sections) if sec.kind == "gauge"][0]
    rows = []

    def sample(s):
        r = probe.sample(s.state)
        band = probe.section_particles(s.state, gauge)
        centre = np.abs(band["eta"]) < DP
        top = band["zeta"][centre].max() + 0.5 * DP if centre.any() else np.nan
        # wetted area: the band's particle volume (dp^3 each at rho0; the density deviates < 1%) per length
        area = band["eta"].size * DP**3 / (2.0 * DP)
        rows.append((s.time, r["depth"][gauge], r["discharge"][gauge], probe.leaked(s.state),
                     *r["surface_elevation"][gauge], top, area, band["u"].mean() if band["u"].size else np.nan))

    sim.run(0.9, sample=sample, sample_interval=0.02)
    return np.array(rows), setup.facts, sim


def settled(rows, facts):
    controller = facts.gauge_controller
    assert controller.done, controller.record()  # matched, or out of corrections or time
    late = rows[rows[:, 0] >= controller.last_change + controller.delay]
    assert len(late) >= 5
    return late


def test_discharge_through_the_gauge_is_q(uniform_run):
    rows, facts, _ = uniform_run
    assert abs(settled(rows, facts)[:, 2].mean() / facts.discharge - 1.0) < 0.03


def test_gauge_depth_is_h0(uniform_run):
    rows, facts, _ = uniform_run
    assert abs(settled(rows, facts)[:, 1].mean() / facts.h0 - 1.0) < 0.05


@pytest.mark.xfail(strict=True, reason=(
    "issue 17 item 3, open: the approach flow carries a standing cross-wave from the inflow section "
    "(docs/method.md), and the gauge sits near its crest. With the column at 1.5 dp and its partial "
    "row spread (4055a53), measured 2026-12-17: inner wall band 0.1068 m against 0.0940 m on the "
    "centreline, 1.3 dp (before, at 2 dp with a central partial row: 1.0-1.3 dp here, 2.0 dp at the "
    "crest of a 1 m pipe)"))
def test_approach_flow_is_flat_across_the_section(uniform_run):
    """Wall bands against the centreline, both read as the highest particle + dp/2 (the same
    measure, so its own bias cancels), time means over the settled flow: within 1 dp."""
    rows, facts, _ = uniform_run
    late = settled(rows, facts)
    inner, outer, centre = late[:, 4].mean(), late[:, 5].mean(), late[:, 6].mean()
    assert abs(inner - centre) < DP and abs(outer - centre) < DP, (inner, outer, centre)


def test_mean_velocity_is_q_over_the_wetted_area(uniform_run):
    """The band's mean velocity against Q / A with A the wetted area the flow really has (its
    particles' volume per length, so the gap the wall particles keep is not counted): 3%."""
    rows, facts, _ = uniform_run
    late = settled(rows, facts)
    assert abs(late[:, 8].mean() / (facts.discharge / late[:, 7].mean()) - 1.0) < 0.03


def test_no_leak_through_the_wall(uniform_run):
    rows, _, sim = uniform_run
    assert rows[:, 3].max() == 0 and sim.lost_left_domain == 0 and sim.lost_bad_density == 0
