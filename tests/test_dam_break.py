"""2D dam break of Koshizuka & Oka (1996) against a peer code, DualSPHysics 5.0, run on the same
set-up (sphflow/data/reference/dam_break_dualsphysics5_ko1996.csv; its header gives every setting).

Asserted: sphflow's surge front is within 3% of DualSPHysics's at the same spacing for
0.3 <= T <= 3 (relative error (Z_sph - Z_peer) / Z_peer on the peer's times), at L/20 and L/40
in the default suite and at L/80 only under ``pytest -m slow``: ``run_dam_break(divisions=80)``
took 81-148 s here with NUMBA_NUM_THREADS=1 on the shared 2-core VM, too long for the default
suite (L/10, L/20 and L/40 together take about 15 s). Also asserted: the front histories converge
with spacing (the gap between successive spacings shrinks by more than 1.5x from L/10-L/20 to
L/20-L/40).

Why 3%. ``run_dam_break`` matches the peer's header wherever sphflow has the option: cubic
spline with h = dp, c0 = 30 m/s, gamma = 7, CFL 0.3, artificial viscosity alpha = 0.1 on fluid
and wall pairs, no density diffusion or shifting, and no Shepard filter (sphflow's default
filters every 35 steps; it is switched off here, as DualSPHysics 5 has none). What cannot be
matched: sphflow integrates with the seed's predictor-corrector, DualSPHysics with its
symplectic scheme; sphflow's walls are two layers of particles on a cell-centred lattice,
DualSPHysics's one layer of dynamic boundary particles from GenCase's boxfill, which also places
the fluid lattice a fraction of dp differently (the peer's Z is shifted so that Z = 1 at T = 0).
The front is the single foremost particle of a tongue running along the floor, where the wall
treatment acts most, so two such codes can differ by about one particle at the tip: at L/20 one
dp is 0.05 L, 3% of Z over much of the run (Z = 1.7 at T = 1.2). 3% therefore allows about one
particle at the tip at L/20, and several at L/40 and L/80. It catches a broken model, not small
changes of it: with the Shepard filter every 35 steps sphflow is within 2.15%, 1.19% and 0.75%
at L/20, L/40 and L/80, and with alpha = 0.05 within 2.69% at L/20.

Measured (``sphflow check dam_break --divisions 20 40 80``, 2026-12-17; docs/method.md):

    spacing                                 L/20    L/40    L/80
    max |error| vs DualSPHysics, T 0.3-3    1.59%   1.05%   0.35%
    at T                                    1.40    1.25    2.74
    sphflow's lead over the experiment,
    T = 2.72                                +13.3%  +17.3%  +19.0%

Against the experiment both codes lead, and lead more as dp falls (DualSPHysics by 12.7%,
16.8% and 18.7% at T = 2.72, interpolated): the model leaves out the experiment's gate lift and
bed friction. That lead is reported (the check's summary.csv, front_comparison.csv and printed
table), not asserted: no untuned model meets a tolerance against the measurement, and asserting
one at a coarse spacing would be tuning by under-resolution.
"""

import math

import numpy as np
import pytest

from sphflow.checks.dam_break import (
    PEER_TOLERANCE,
    dam_break_convergence,
    dam_break_summary,
    dualsphysics_front,
    peer_comparison,
    run_dam_break,
)

TOLERANCE = 0.03  # relative, against DualSPHysics 5.0 at the same spacing (see the docstring)


@pytest.fixture(scope="module")
def fronts():
    return {d: run_dam_break(divisions=d) for d in (10, 20, 40)}


@pytest.mark.parametrize("divisions", [20, 40, pytest.param(80, marks=pytest.mark.slow)])
def test_front_within_3_percent_of_dualsphysics(request, divisions):
    result = run_dam_break(divisions=80) if divisions == 80 else request.getfixturevalue("fronts")[divisions]
    c = peer_comparison(result)
    assert c["T"].min() >= 0.3 and 2.95 < c["T"].max() <= 3.0 and len(c) > 50
    worst = c.loc[c["relative_error"].abs().idxmax()]
    assert abs(worst["relative_error"]) < TOLERANCE, (
        f"L/{divisions}: front {worst['relative_error']:+.2%} from DualSPHysics's at T = {worst['T']:.2f}")


def test_the_picture_draws_the_asserted_tolerance():
    assert PEER_TOLERANCE == TOLERANCE


def test_peer_front_has_the_three_spacings_and_starts_at_the_column():
    peer = dualsphysics_front()
    assert sorted(peer) == [20, 40, 80]
    for front in peer.values():
        assert front["Z"].iloc[0] == pytest.approx(1.0)
        assert np.all(np.diff(front["Z"]) >= 0)


def test_summary_reports_the_peer_and_the_experiment_per_spacing(fronts):
    assert peer_comparison(fronts[10]) is None  # the peer has no L/10 run
    summary = dam_break_summary(list(fronts.values())).set_index("spacing")
    assert list(summary.index) == ["L/10", "L/20", "L/40"]
    assert math.isnan(summary.loc["L/10", "peer_max_abs_error"])
    worst = peer_comparison(fronts[20])["relative_error"].abs().max()
    assert summary.loc["L/20", "peer_max_abs_error"] == pytest.approx(worst)
    # reported, not asserted: the lead over the experiment at T = 2.72 and its largest error
    for column in ("experiment_error_T2.719", "experiment_max_abs_error_T<=2", "experiment_max_abs_error_T<=3"):
        assert np.isfinite(summary[column]).all()
    assert summary.loc["L/20", "experiment_error_T2.719"] == pytest.approx(fronts[20].error_at(2.719))


def test_front_history_converges_with_spacing(fronts):
    _, gaps = dam_break_convergence(list(fronts.values()))
    coarse_gap, fine_gap = gaps["max_gap_Z"]
    assert fine_gap < coarse_gap / 1.5
    assert gaps["observed_order"].iloc[1] > math.log2(1.5)


def test_convergence_table_holds_each_spacing_at_the_measured_times(fronts):
    table, gaps = dam_break_convergence([fronts[40], fronts[10], fronts[20]])  # any order
    assert list(gaps["dp_fine_m"]) == sorted(gaps["dp_fine_m"], reverse=True)
    assert np.allclose(table["Z_L/20"], fronts[20].comparison["Z_sph"])
    assert np.allclose(table["error_L/10"], fronts[10].comparison["relative_error"])


def test_front_starts_at_column_and_moves_forward(fronts):
    h = fronts[20].history
    assert h["Z"].iloc[0] == pytest.approx(1.0)
    assert np.all(np.diff(h["Z"]) >= -1e-9)
