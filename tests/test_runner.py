"""One real run end to end through run_one: the file, its configuration, failures as results.

The runs are tiny (a 0.3 m + 45 degree + 0.2 m pipe bend at dp = 20 mm, 0.3 s), so only
bookkeeping is asserted here, not physics: the physics of the probes and the classification
are checked by the calibration runs (docs/method.md, "Tests"). Tolerances: the CV(RMSE) stored
by the runner must equal the one recomputed from the run file's own profile to 1e-12 (the
same numbers through the same function); discharge and counts are exact.
"""

import json
import math

import numpy as np
import pandas as pd
import pytest

from sphflow.api import build_simulation
from sphflow.config import ConfigError, FluidConfig, NumericsConfig, RunConfig, TimeConfig, run_id
from sphflow.diagnostics.loss import profile_cv_rmse
from sphflow.io.gauge_cache import GaugeCache, inflow_key
from sphflow.io.runfile import read_run_file
from sphflow.io.runlog import read_summaries
from sphflow.study.cost import estimate_run
from sphflow.run import run_one
from sphflow.sph.neighbours import CELLS_PER_SUPPORT
from sphflow.scenefile import config_from_mapping
from sphflow.hydraulics import discharge_from_froude
from sphflow.scenes import PipeBend
from sphflow.scenes.gauge_matching import column_with, supercritical_counts


def tiny_bend(**numerics):
    return RunConfig(
        scene=PipeBend(upstream_length=0.3, downstream_length=0.2, gauge_distance=0.1, h0_over_D=0.6, froude=3.0),
        fluid=FluidConfig(sound_speed=35.0),
        numerics=NumericsConfig(dp=0.02, **numerics),
        time=TimeConfig(t_end=0.3, output_interval=0.01, stop_when_steady=False),
    )


@pytest.fixture(scope="module")
def reference_csv(tmp_path_factory):
    path = tmp_path_factory.mktemp("ref") / "inner.csv"
    pd.DataFrame({"theta_deg": [10.0, 20.0, 30.0, 40.0], "z_m": [0.09, 0.095, 0.1, 0.1]}).to_csv(path, index=False)
    return path


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory, reference_csv):
    folder = tmp_path_factory.mktemp("run")
    config = tiny_bend()
    flow_class = run_one(config, folder / "run.nc", log_path=folder / "run.log", reference_profile=reference_csv)
    return config, folder, flow_class


def test_run_file_holds_the_resolved_configuration_and_results(tiny_run):
    config, folder, flow_class = tiny_run
    ds = read_run_file(folder / "run.nc")
    assert ds.attrs["status"] == "complete" and ds.attrs["run_id"] == run_id(config)
    assert flow_class in ("no_turning", "helical", "choking", "unstable")
    # the saved configuration rebuilds the same run: same run_id, so the same content address
    saved = json.loads(ds.attrs["parameters"])
    assert run_id(config_from_mapping(saved, "run file")) == run_id(config)
    assert ds["time"].size >= 25 and float(ds["time"][-1]) == pytest.approx(0.3, abs=0.011)
    # the neighbour grid it ran with (cells of side 2h / CELLS_PER_SUPPORT), like its thread count
    assert ds.attrs["cell_side_over_h"] == pytest.approx(2.0 / CELLS_PER_SUPPORT)
    # 0.3 s is too short to become steady: the steady means are then NaN, never a number made
    # from an unsteady window, and the classification says it was made without a steady window
    steady = math.isfinite(float(ds["steady_from"]))
    assert steady == math.isfinite(float(ds["gauge_depth_mean"])) == math.isfinite(float(ds["discharge_mean"]))
    assert json.loads(ds.attrs["classification_evidence"])["steady"] is steady
    log = (folder / "run.log").read_text()
    (summary,) = read_summaries(folder / "run.log")
    assert summary["run_id"] == run_id(config) and summary["steps"] == int(ds.attrs["steps"]) > 0
    assert f"run {run_id(config)} started" in log and f"run {run_id(config)} ended: {flow_class}" in log


def test_dry_run_cost_estimate_matches_the_real_run(tiny_run):
    """The dry run's steps, t_end / (C h / (c0 + V)), against a real run to t_end: the real dt
    takes the largest local c + |mu|, which the energy bound V and c0 only approximate
    (compressed fluid at walls raises c). Allowed: real steps 0.8-1.3x the estimate (the 4.5 mm
    calibration run: 1.18x). The particles: at least what the scene starts with, since the
    estimate fills the whole reach at h0 (the 4.5 mm run: 242.6k estimated, 244.7k at its end)."""
    config, folder, _ = tiny_run
    ds = read_run_file(folder / "run.nc")
    cost = estimate_run(config)
    assert 0.8 * cost.steps <= int(ds.attrs["steps"]) <= 1.3 * cost.steps
    assert cost.particles >= build_simulation(config)[0].state.n_active


def test_stored_cv_rmse_is_eq13_of_the_stored_profile(tiny_run, reference_csv):
    _, folder, flow_class = tiny_run
    ds = read_run_file(folder / "run.nc")
    ref = pd.read_csv(reference_csv)
    inner = ds["mean_surface_elevation"].sel(side="inner").values
    expected, why = profile_cv_rmse("theta_deg", ref.theta_deg.values, ref.z_m.values,
                                    ds["theta"].values, ds["s"].values, inner)
    stored = float(ds["cv_rmse"])
    if math.isnan(expected):
        assert math.isnan(stored) and why
    else:
        assert stored == pytest.approx(expected, rel=1e-12, abs=1e-15)


def test_numerical_failure_is_an_unstable_result(tmp_path):
    # c0 = 3 m/s against a 3 m/s inflow breaks weak compressibility: the run must end as a
    # classified result with a reason, not an exception, and its file must be written.
    config = tiny_bend()
    config = RunConfig(scene=config.scene, fluid=FluidConfig(sound_speed=3.0), numerics=config.numerics,
                       time=config.time)
    flow_class = run_one(config, tmp_path / "bad.nc", allow_unsafe=("fluid.sound_speed",))
    ds = read_run_file(tmp_path / "bad.nc")
    assert flow_class == "unstable" and ds.attrs["failure_reason"]
    for name in ("beta", "xi", "cv_rmse"):
        assert math.isnan(float(ds[name]))  # no number is made up for a failed run


def test_bad_input_is_refused_before_anything_is_written(tmp_path):
    target = tmp_path / "run.nc"
    target.write_bytes(b"an earlier result")
    bad = RunConfig(scene=PipeBend(h0_over_D=1.2), numerics=NumericsConfig(dp=0.02), time=TimeConfig(t_end=0.3))
    with pytest.raises(ConfigError, match=r"scene.h0_over_D = 1.2 .*allowed"):
        run_one(bad, target, log_path=tmp_path / "run.log")
    assert target.read_bytes() == b"an earlier result" and not (tmp_path / "run.log").exists()


@pytest.mark.xdist_group("gauge_cache_matched")  # long, and shares no module fixture: a unit of its own (tests/conftest.py)
def test_a_matched_column_is_cached_and_the_next_run_of_that_inflow_starts_from_it(tmp_path):
    # A loose tolerance (the largest allowed, 20%) so that the tiny run matches at its first
    # measurement (h0/D = 0.5: at h0/D = 0.6 the 20 mm lattice's column gives 22% too deep); a second run of the same inflow through a longer bend must take the column
    # from the cache (the bend is not part of the key) and record where it came from.
    def config(deflection):
        base = tiny_bend()
        scene = PipeBend(upstream_length=0.3, downstream_length=0.2, gauge_distance=0.1, h0_over_D=0.5, froude=3.0,
                         deflection_deg=deflection, gauge_tolerance=0.2)
        # 0.55 s: the controller only starts when its first measurement (0.26 s here) fits in
        # half the run
        time = TimeConfig(t_end=0.55, output_interval=0.01, stop_when_steady=False)
        return RunConfig(scene=scene, fluid=base.fluid, numerics=base.numerics, time=time)

    cache = tmp_path / "cache"
    run_one(config(45.0), tmp_path / "a.nc", gauge_cache=cache)
    first = json.loads(read_run_file(tmp_path / "a.nc").attrs["gauge_matching"])
    assert first["matched"] and first["started_from"] == "uniform velocity V0"
    entries = list(cache.glob("*.json"))
    assert len(entries) == 1 and json.loads(entries[0].read_text())["particles_per_slice"] == first["particles_per_slice"]
    run_one(config(60.0), tmp_path / "b.nc", gauge_cache=cache)
    second = json.loads(read_run_file(tmp_path / "b.nc").attrs["gauge_matching"])
    assert second["started_from"].startswith("cache ") and second["corrections"] == 0
    assert second["particles_per_slice"] == first["particles_per_slice"]


@pytest.mark.xdist_group("gauge_cache_corrected")  # long, and shares no module fixture: a unit of its own (tests/conftest.py)
def test_a_cached_column_that_had_to_be_corrected_is_replaced_by_the_better_one(tmp_path):
    # A cache entry that is off (the supercritical column whose top is nearest 1.5 h0 at
    # dp = 20 mm, h0/D = 0.5: 20 particles per slice at delta_z = 1.5 dp) is the start; the
    # controller corrects it within the run and the entry must then hold the corrected column,
    # so the next run of this inflow does not repeat the work. An entry that does not fit the
    # lattice at all is ignored, not a crash.
    base = tiny_bend()
    # delta_z pinned at 1.5 dp (the default until 2026-12-17): the lattice counts this scenario
    # was measured on; what it tests is the cache, not the column's gap
    scene = PipeBend(upstream_length=0.3, downstream_length=0.2, gauge_distance=0.1, h0_over_D=0.5, froude=3.0,
                     gauge_tolerance=0.2, buffer_offset_dp=1.5)
    time = TimeConfig(t_end=0.6, output_interval=0.01, stop_when_steady=False)
    config = RunConfig(scene=scene, fluid=base.fluid, numerics=base.numerics, time=time)
    cache = GaugeCache(tmp_path / "cache")
    key = inflow_key(config)
    cache.store(key, {"particles_per_slice": 10_000})
    run_one(config, tmp_path / "ignored.nc", gauge_cache=cache.folder)
    ignored = json.loads(read_run_file(tmp_path / "ignored.nc").attrs["gauge_matching"])
    assert ignored["started_from"] == "uniform velocity V0"
    dp, offset, h0 = config.numerics.dp, scene.buffer_offset_dp * config.numerics.dp, scene.h0_over_D * scene.diameter
    q = float(discharge_from_froude(scene.froude, h0, scene.diameter, config.fluid.gravity))
    deep = min(supercritical_counts(scene.diameter, dp, offset, q, config.fluid.gravity),
               key=lambda n: abs(column_with(scene.diameter, dp, offset, n).top - 1.5 * h0))
    cache.store(key, {"particles_per_slice": deep})
    run_one(config, tmp_path / "a.nc", gauge_cache=cache.folder)
    record = json.loads(read_run_file(tmp_path / "a.nc").attrs["gauge_matching"])
    assert record["started_from"].startswith("cache ") and record["corrections"] >= 1 and record["matched"]
    assert record["history"][0]["particles_per_slice"] == deep and record["particles_per_slice"] < deep
    assert cache.lookup(key)["particles_per_slice"] == record["particles_per_slice"]
