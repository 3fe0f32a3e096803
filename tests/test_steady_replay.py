"""The steady-window replay is the runner's own detection and summary, read again from a run file.

A replay with the run's own window must give back exactly what the run wrote (steady_from,
class, both wave angles, xi, gauge depth): it re-derives the restarts of the gauge match, the
earliest stop and the averaging from the file alone, so any drift from the runner shows here.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from sphflow.diagnostics.steady import SteadyDetector, first_steady_sample
from sphflow.diagnostics.steady_replay import last_windows, replay, window_halves

ROOT = Path(__file__).resolve().parent.parent
#: Runs kept in git (results/README.md) of three kinds: an onset-search run (15 mm, gauge
#: matched), the stability study (15 mm, a choking run never steady and an inconclusive one) and
#: the 7 mm calibration run (no time left for the gauge match's second correction).
KEPT = ["results/onset_search_15mm/runs/e21d05675426.nc", "results/stability_15mm/runs/206d668c4333.nc",
        "results/stability_15mm/runs/736e67ea19d9.nc", "results/sensitivity_dp_delta_z_1p5dp/runs/257ceaf9707a.nc"]


def _same(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


@pytest.mark.parametrize("name", KEPT)
def test_replay_with_the_runs_own_window_gives_back_its_results(name):
    with xr.open_dataset(ROOT / name) as ds:
        ds.load()
    r = replay(ds, 0.2)
    assert _same(r.steady_from, float(ds.steady_from))
    assert r.flow_class == int(ds.flow_class)
    # the two stability runs predate beta_crown/beta_invert; their classes have no angle (beta NaN)
    assert _same(r.beta_crown, float(ds["beta_crown"] if "beta_crown" in ds else ds["beta"]))
    assert _same(r.beta_invert, float(ds["beta_invert"] if "beta_invert" in ds else ds["beta"]))
    assert _same(r.xi, float(ds.xi)) and _same(r.gauge_depth_mean, float(ds.gauge_depth_mean))
    assert r.stop == pytest.approx(ds.attrs["simulated_time_s"], abs=0.011)  # the last sample, 0.01 s apart


def test_a_shorter_window_stops_no_later_on_the_calibration_run():
    with xr.open_dataset(ROOT / KEPT[-1]) as ds:
        ds.load()
    own, short = replay(ds, 0.2), replay(ds, 0.1)
    assert short.stop < own.stop and short.flow_class == own.flow_class
    older, newer = window_halves(ds)
    assert older.steady_from == own.steady_from and newer.stop == own.stop


def test_an_earlier_earliest_stop_replays_the_runners_own_at_its_value_and_stops_no_later():
    # The 4.5 mm calibration run stopped at its earliest stop (1.5 transits): replayed with the
    # runner's own number of transits it gives back its results; with fewer, it stops sooner.
    from sphflow.scenes.steady_watch import TRANSITS_BEFORE_STEADY

    with xr.open_dataset(ROOT / "results/sensitivity_dp/runs/4d4cca515f7f.nc") as ds:
        ds.load()
    own, same = replay(ds, 0.2), replay(ds, 0.2, TRANSITS_BEFORE_STEADY)
    for name in ("steady_from", "stop", "flow_class", "beta_crown", "beta_invert", "xi", "gauge_depth_mean"):
        assert _same(getattr(same, name), getattr(own, name)), name
    assert own.stop == pytest.approx(ds.attrs["simulated_time_s"], abs=0.011)
    sooner = replay(ds, 0.2, 1.0)
    assert sooner.stop < own.stop and sooner.flow_class == own.flow_class


def test_first_steady_sample_is_the_detector_replayed():
    rng = np.random.default_rng(7)
    # a drift that dies out, plus noise, in 3 signals; the detector restarts at sample 30
    n, window = 200, 12
    t = np.arange(n)
    signals = np.exp(-t / 25.0)[:, None] * [1.0, -2.0, 0.5] + 0.01 * rng.standard_normal((n, 3))
    detector = SteadyDetector(window, 0.005, min_samples=40, noise_z=2.0)
    stopped = None
    for i, row in enumerate(signals):
        if i <= 30:
            detector.restart()
        if detector.add(row) and stopped is None:
            stopped = detector.steady_at
    assert stopped is not None
    assert first_steady_sample(signals, window, 0.005, 2.0, first=30, min_samples=40) == stopped


def test_the_last_windows_of_a_run_that_stopped_steady_are_its_own_results():
    # a run stops at the end of its steady window, so its last two windows are that window
    with xr.open_dataset(ROOT / KEPT[-1]) as ds:
        ds.load()
    whole, older, newer = last_windows(ds)
    assert whole.flow_class == int(ds.flow_class) and whole.xi == float(ds.xi)
    assert whole.gauge_mean == float(ds.gauge_depth_mean)
    assert _same(whole.angles["beta_crown"], float(ds.beta_crown))
    assert _same(whole.angles["beta_invert"], float(ds.beta_invert))
    np.testing.assert_array_equal(whole.mean_surface, ds.mean_surface_elevation.values)
    assert older.steady_from == float(ds.steady_from) and newer.stop == pytest.approx(float(ds.time[-1]))


def test_the_last_windows_of_a_run_never_steady_average_its_last_samples():
    # the experiment-length scene at 7 mm ran to t_end = 4 s without a steady window
    # (results/README.md, scene_length_7mm); its probe record is what it is averaged over
    with xr.open_dataset(ROOT / "results/scene_length_7mm/runs/bbf9549a6147.nc") as ds:
        ds.load()
    assert math.isnan(float(ds.steady_from)) and math.isnan(float(ds.gauge_depth_mean))
    whole, older, newer = last_windows(ds)
    samples = 2 * 20  # two windows of 0.2 s at 0.01 s
    assert whole.gauge_mean == pytest.approx(float(np.nanmean(ds.gauge_depth.values[-samples:])), rel=1e-12)
    assert older.steady_from == pytest.approx(float(ds.time[-samples]))
    # the classification of the unsteady run already looked at that span: the same angle
    assert whole.angles["beta_crown"] == float(ds.beta_crown)
    outer = whole.mean_surface[:, 1]
    assert np.isfinite(outer).all() and np.nanmax(outer) < 0.15  # wetted everywhere, below the crown


def test_xis_standard_error_predicts_how_far_the_kept_runs_two_windows_part():
    """Each of the kept runs' two steady windows gives its own xi: if the batch-means standard
    error of the whole window is right, their difference d has E[d^2] = 4 SE^2 (independent
    batches: d^2 / 4 SE^2 is 3 Beta(1/2, 1), of mean 1 and standard deviation 0.9). Over the
    kept runs that mean is 1.35; with 8 batches of 0.05 s it was 2.1, and the standard deviation
    over sqrt(samples) gives over 10. The bounds allow 1 +- 3 standard deviations of the mean
    over 30 runs, and no more on the low side (which the slow heads do not reach)."""
    ratios, seen = [], set()
    for path in sorted(ROOT.glob("results/*/runs/*.nc")):
        if path.name in seen:  # a run kept in two studies counts once
            continue
        with xr.open_dataset(path) as ds:
            ds.load()
        if "specific_energy" not in ds or not math.isfinite(float(ds.xi)):
            continue
        halves = window_halves(ds)
        whole = replay(ds, 0.2)
        if halves is None or not math.isfinite(whole.xi_std_error):
            continue
        seen.add(path.name)
        assert _same(whole.xi, float(ds.xi))
        ratios.append((halves[0].xi - halves[1].xi) ** 2 / (4 * whole.xi_std_error**2))
    assert len(ratios) >= 30
    assert 0.5 < float(np.mean(ratios)) < 1.0 + 3 * 0.9 / math.sqrt(len(ratios))
