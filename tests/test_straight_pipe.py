"""Uniform supercritical flow in a straight pipe (issue 3, item 8).

The calibration inflow (h0/D = 0.6, Fr0 = 2.28) in the D = 0.15 m pipe, with the gauge-depth
match on (sphflow.scenes.gauge_matching), at dp = 12.5 mm in the default suite and at the
issue's 10 mm under ``pytest -m slow`` (the same tests, parametrized). Once the match has settled
(from its last change of the column plus the controller's own delay, the travel time of the slow
characteristic to the gauge), the issue's tolerances apply, the same at both spacings:

- the time-mean gauge depth is within 5% of h0 (the controller aims at 2%; the rest is the
  sampling noise of a depth that swings by about +-2% over 0.1 s at 10 mm);
- the discharge through the gauge is within 3% of Q;
- no particle leaks through the wall, and none is lost from the domain or for bad density.
- the free surface is flat across the section within 1 dp (issue 17 item 3);
- the band's mean velocity is Q over the wetted area the flow really has within 3%.
The controller's own 2% target is not asserted: its reading has a standard deviation of 1-1.5%
of h0 at 10 mm, so whether the last reading falls inside 2% is round-off-sensitive. The
settled flow is what the issue bounds.

Measured 2026-12-17 (one numba thread, the column at delta_z = dp, the default since then):
at 10 mm the first column (98 particles per slice) gave 0.0911 m, matched; the settled mean
depth is 1.2% above h0, the discharge 1.4% below Q, the mean velocity 1.4% below Q / A, the
wall bands 0.10 dp above the centreline. At 12.5 mm the first column (54) gave 0.0843 m, one
correction (56) 0.0882 m with no time for another; settled: depth 2.1% below h0, discharge
0.4% below Q, velocity 0.3% below Q / A, wall bands 0.45 dp above the centreline, no particle
lost. A single discharge sample at 12.5 mm swings by about 3% (standard deviation), so the mean
of its 18 samples is good to about 0.7%, well inside 3%. With the column at delta_z = 1.5 dp
(before) the wall bands stood 1.1-1.3 dp above the centreline at 10 mm, and with the pair loop's
sums in another order (the same sums to 1e-16) the settled depth moved by 0.4% of h0 and the
wall bands by 0.2 dp: the round-off spread these bounds leave room for.
"""

import numpy as np
import pytest

from sphflow.api import build_simulation
from sphflow.config import NumericsConfig, RunConfig, TimeConfig
from sphflow.scenes import StraightPipe

COARSE_DP = 0.0125

#: (dp [m], sample interval [s]): the CI spacing, and the issue's 10 mm under ``pytest -m slow``
#: (about 2.5x the cost). The gauge's discharge swings more from sample to sample at the coarser
#: spacing (fewer particles in its band), so its mean takes twice the samples there; sampling
#: only reads the state, so the run itself is the same.
SPACINGS = [pytest.param((COARSE_DP, 0.01), id="12.5mm"),
            pytest.param((0.01, 0.02), id="10mm", marks=pytest.mark.slow)]


@pytest.fixture(scope="module", params=SPACINGS)
def uniform_run(request):
    dp, interval = request.param
    scene = StraightPipe(length=0.5, gauge_distance=0.2)
    # A fixed-length run (this test steps it to t_end itself and checks the settled part), so the
    # controller may correct until late in it.
    config = RunConfig(scene=scene, numerics=NumericsConfig(dp=dp, alpha=0.0),
                       time=TimeConfig(t_end=0.9, stop_when_steady=False))
    sim, setup = build_simulation(config)
    probe = setup.facts.probe
    gauge = [k for k, sec in enumerate(setup.facts.sections) if sec.kind == "gauge"][0]
    rows = []

    def sample(s):
        r = probe.sample(s.state)
        band = probe.section_particles(s.state, gauge)
        centre = np.abs(band["eta"]) < dp
        top = band["zeta"][centre].max() + 0.5 * dp if centre.any() else np.nan
        # wetted area: the band's particle volume (dp^3 each at rho0; the density deviates < 1%) per length
        area = band["eta"].size * dp**3 / (2.0 * dp)
        rows.append((s.time, r["depth"][gauge], r["discharge"][gauge], probe.leaked(s.state),
                     *r["surface_elevation"][gauge], top, area, band["u"].mean() if band["u"].size else np.nan))

    sim.run(0.9, sample=sample, sample_interval=interval)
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


def test_approach_flow_is_flat_across_the_section(uniform_run):
    """Wall bands against the centreline, both read as the highest particle + dp/2 (the same
    measure, so its own bias cancels), time means over the settled flow: within 1 dp (issue 17
    item 3). The standing cross-wave this bounds came from the buffer column's gap: at delta_z =
    1.5 dp it was 1.1-1.3 dp at 10 mm (a strict expected failure here until 2026-12-17); with the
    column at delta_z = dp, measured 2026-12-17 with one numba thread: 0.10 dp at 10 mm, 0.45 dp
    at 12.5 mm (0.38 dp at 7.5 mm)."""
    rows, facts, sim = uniform_run
    dp = sim.numerics.dp
    late = settled(rows, facts)
    inner, outer, centre = late[:, 4].mean(), late[:, 5].mean(), late[:, 6].mean()
    assert abs(inner - centre) < dp and abs(outer - centre) < dp, (inner, outer, centre)


def test_mean_velocity_is_q_over_the_wetted_area(uniform_run):
    """The band's mean velocity against Q / A with A the wetted area the flow really has (its
    particles' volume per length, so the gap the wall particles keep is not counted): 3%."""
    rows, facts, _ = uniform_run
    late = settled(rows, facts)
    assert abs(late[:, 8].mean() / (facts.discharge / late[:, 7].mean()) - 1.0) < 0.03


def test_no_leak_through_the_wall(uniform_run):
    rows, _, sim = uniform_run
    assert rows[:, 3].max() == 0 and sim.lost_left_domain == 0 and sim.lost_bad_density == 0
