"""Synthetic results folders for the report tests, written with sphflow.io (docs/run_file_schema.md).

``write_calibration_study`` mimics the seed's sensitivity runs (calibration case h0/D = 0.6,
Fr0 = 2.28; α and Δp0 varied one at a time, plus one run without the Shepard filter that went
unstable); ``write_onset_study`` a small (h0/D, Fr0) grid with one run that has no run file.
The numbers are made up for the tests and mean nothing physically. The tests here check
that the files follow the schema as the report reads it.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import xarray as xr

from sphflow.io import (aggregate_runs, build_run_dataset, read_summary, run_file_status, write_run_file,
                        write_study_file)
from sphflow.report.collect import load_study_results

D, R, THETA = 0.15, 0.45, 45.0
BEND_THETA = np.linspace(5.0, 40.0, 8)


def parameters(alpha=0.0, dp=0.0045, shepard=35, h0_over_D=0.6, froude=2.28, courant=0.3, c0=30.0, dz=2.0):
    return {"schema_version": 1,
            "scene": {"name": "pipe_bend", "diameter": D, "bend_radius": R, "deflection_deg": THETA, "h0_over_D": h0_over_D,
                      "froude": froude, "buffer_offset_dp": dz},
            "fluid": {"rho0": 1000.0, "gamma": 7.0, "sound_speed": c0, "gravity": 9.81},
            "numerics": {"dp": dp, "coef_h": 1.0, "alpha": alpha, "courant": courant, "shepard_every": shepard},
            "time": {"t_end": 2.0, "output_interval": 0.5, "max_steps": 0}}


def run_dataset(run_id, params, flow_class, beta, xi, cv=np.nan, wall=100.0, failure="", wobble=0.0,
                attrs=None, xi_std_error=np.nan) -> xr.Dataset:
    """A small run file built by sphflow.io.build_run_dataset: 12 sections (gauge, upstream,
    8 bend, 2 downstream), 5 samples."""
    kinds = ["gauge", "upstream"] + ["bend"] * 8 + ["downstream"] * 2
    theta = np.r_[np.nan, np.nan, BEND_THETA, np.nan, np.nan]
    s = np.r_[-0.5, -0.1, np.deg2rad(BEND_THETA) * R, 0.5, 0.8]
    h0 = params["scene"]["h0_over_D"] * D
    bump = np.where(np.isfinite(theta), np.sin(np.pi * np.nan_to_num(theta) / THETA), 0.0)
    inner = h0 * (1.0 - 0.3 * bump) * (1.0 + wobble * np.cos(np.arange(12)))
    outer = h0 * (1.0 + 0.6 * bump)
    mean = np.stack([inner, outer], axis=1)
    dp = params["numerics"]["dp"]
    particles = int(2e-4 / dp**3)
    steps = int(4.0 / dp)
    all_attrs = {"run_id": run_id, "parameters": params, "status": "complete", "failure_reason": failure,
                 "wall_time_s": float(wall), "steps": steps, "particles": particles,
                 "particle_steps": particles * steps, "simulated_time_s": 2.0,
                 "date_created": "2025-01-01T00:00:00Z", "sphflow_version": "0.1.0", "numba_version": "0.60.0",
                 "numpy_version": "2.0.0", "xarray_version": "2024.1.0", "git_commit": "0123456789abcdef0123"}
    all_attrs.update(attrs or {})
    return build_run_dataset(
        time=np.linspace(0.0, 2.0, 5), s=s, theta_deg=theta, section_kind=kinds,
        series={"surface_elevation": np.broadcast_to(mean, (5, 12, 2)).copy(), "gauge_depth": np.full(5, h0)},
        means={"mean_surface_elevation": mean},
        results={"flow_class": flow_class, "beta": beta, "xi": xi, "xi_std_error": xi_std_error, "cv_rmse": cv,
                 "steady_from": 1.0,
                 "gauge_depth_mean": h0,
                 "discharge_mean": params["scene"]["froude"] * np.sqrt(9.81 * D * h0**4)},  # the nominal Q
        attrs=all_attrs)


def write_study(folder: Path, name: str, rows: list[dict], swept: list[str], base: dict) -> Path:
    """runs/<run_id>.nc for every row, and study.nc made by sphflow.io.aggregate_runs (which lists
    the runs that are not complete in ``skipped_runs``)."""
    (folder / "runs").mkdir(parents=True, exist_ok=True)
    paths = [write_run_file(row["ds"], folder / "runs" / f"{row['run_id']}.nc") for row in rows]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the skipped (failed) runs are intended
        study = aggregate_runs(paths, study_name=name, axes=swept,
                               case_labels={r["run_id"]: r["case"] for r in rows}, base_parameters=base)
    write_study_file(study, folder / "study.nc")
    return folder


def _row(run_id, params, flow_class, beta, xi, case, **kw):
    return {"run_id": run_id, "ds": run_dataset(run_id, params, flow_class, beta, xi, **kw), "case": case}


def write_calibration_study(folder: Path, attrs=None) -> Path:
    """α ∈ {0, 0.01, 0.1, 0.2} at Δp0 = 4.5 mm and Δp0 ∈ {3.5, 4.5, 6, 7} mm at α = 0: 7 run files."""
    case = "calibration h0/D = 0.6, Fr0 = 2.28"
    rows = []
    for alpha, dp, beta, xi, wobble, wall in (
            (0.0, 0.0035, 22.0, 0.10, 0.00, 900.0), (0.0, 0.0045, 23.0, 0.11, 0.02, 300.0),
            (0.0, 0.0060, 26.0, 0.14, 0.05, 90.0), (0.0, 0.0070, 28.0, 0.16, 0.08, 50.0),
            (0.01, 0.0045, 23.5, 0.20, 0.04, 310.0), (0.1, 0.0045, 24.0, 0.24, 0.06, 305.0),
            (0.2, 0.0045, np.nan, 0.30, 0.10, 320.0)):
        p = parameters(alpha=alpha, dp=dp)
        rows.append(_row(f"cal{len(rows):02d}", p, 1 if np.isfinite(beta) else 0, beta, xi, case, wobble=wobble,
                         wall=wall, attrs=attrs))
    return write_study(folder, "calibration", rows, ["numerics.alpha", "numerics.dp"], parameters())


def write_onset_study(folder: Path) -> Path:
    """(h0/D, Fr0) grid at the calibrated numerics: 6 complete runs, one unstable (flow class 3) and one
    whose worker died (status failed, so not in study.nc)."""
    rows = []
    for h, fr, cls, beta in ((0.4, 2.5, 0, np.nan), (0.4, 3.5, 1, 20.0), (0.6, 1.8, 0, np.nan),
                             (0.6, 2.4, 1, 22.0), (0.6, 3.0, 1, 18.0), (0.7, 2.8, 2, 15.0)):
        p = parameters(h0_over_D=h, froude=fr)
        rows.append(_row(f"ons{len(rows):02d}", p, cls, beta, 0.2, f"h0/D = {h}, Fr0 = {fr}"))
    rows.append(_row("ons07", parameters(h0_over_D=0.5, froude=3.2), 3, np.nan, np.nan, "h0/D = 0.5, Fr0 = 3.2",
                     failure="fluid penetrated the wall (1.2 % of particles leaked)"))
    rows.append(_row("ons06", parameters(h0_over_D=0.7, froude=1.6), 0, np.nan, np.nan, "h0/D = 0.7, Fr0 = 1.6",
                     failure="worker died (out of memory)", attrs={"status": "failed"}))
    return write_study(folder, "onset", rows, ["scene.h0_over_D", "scene.froude"], parameters())


def write_snapshots(folder: Path) -> None:
    """Two inflow-test snapshots (δz = 1 and 2 Δp0) as inflow_snapshot*.npz."""
    rng = np.random.default_rng(1)
    for dz in (1.0, 2.0):
        x = np.r_[rng.uniform(0, 0.2, 300), np.linspace(0, 0.2, 60), rng.uniform(-0.05, 0, 60)]
        z = np.r_[rng.uniform(0.002 * dz, 0.05, 300), np.zeros(60), rng.uniform(0.002 * dz, 0.05, 60)]
        kind = np.r_[np.zeros(300), np.ones(60), np.full(60, 2)].astype(np.int8)
        np.savez(folder / f"inflow_snapshot_dz{dz:g}.npz", x=x, z=z, kind=kind, delta_z_over_dp=dz, time=0.5)


def test_synthetic_run_files_follow_the_schema(tmp_path):
    folder = write_calibration_study(tmp_path / "calibration")
    for path in sorted((folder / "runs").glob("*.nc")):
        assert read_summary(path).complete
        with xr.open_dataset(path) as ds:
            assert set(ds["mean_surface_elevation"].dims) == {"section", "side"}
        assert run_file_status(path) == ("complete", "")
    study = load_study_results(folder)
    assert len(study.table) == 7 and len(study.datasets) == 7
    assert study.swept == ["numerics.alpha", "numerics.dp"]
    assert study.table.loc["cal03", "numerics.dp"] == 0.007
    assert study.base["numerics.dp"] == 0.0045
    assert study.snapshots == []
    write_snapshots(folder / "runs")
    assert [p.name for p in load_study_results(folder).snapshots] == ["inflow_snapshot_dz1.npz", "inflow_snapshot_dz2.npz"]


def test_a_failed_run_is_kept_with_its_reason(tmp_path):
    study = load_study_results(write_onset_study(tmp_path / "onset"))
    assert study.table.loc["ons06", "status"] == "failed"
    assert "worker died" in study.table.loc["ons06", "failure_reason"]
    assert np.isnan(study.table.loc["ons06", "flow_class"])
    assert "ons06" not in study.datasets
    assert study.swept == ["scene.h0_over_D", "scene.froude"]
    assert [n for n in study.notes if "ons06" in n] == ["ons06.nc: not complete (status = 'failed'); its results "
                                                         "are not used"]  # said once, not again from skipped_runs
