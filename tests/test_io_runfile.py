"""Tests for sphflow.io.runfile: the run-file contract of docs/run_file_schema.md.

Synthetic runs of a few samples only: what is checked is the file, not the physics.
"""

from __future__ import annotations

import datetime as dt
import json
import math
import os
import re
from pathlib import Path

import netCDF4
import numpy as np
import pytest
import xarray as xr

from sphflow.diagnostics.classify import FLOW_CLASSES
from sphflow.io import runfile as rf
from sphflow.io.runfile import (
    REQUIRED_VARIABLES,
    SECTION_KINDS,
    SIDES,
    build_run_dataset,
    read_run_file,
    run_file_status,
    write_run_file,
)

KINDS = ["gauge", "upstream", "bend", "bend", "downstream"]
S = [-0.6, -0.3, 0.0, 0.2, 0.5]
THETA = [math.nan, math.nan, 0.0, 45.0, math.nan]
PARAMETERS = {
    "schema_version": 1,
    "scene": {"name": "pipe_bend", "h0_over_D": 0.6, "froude": 2.3},
    "numerics": {"dp": 0.0045, "alpha": 0.0},
    "time": {"t_end": 1.0, "output_interval": 0.01},
}


def run_inputs(nt: int = 4, seed: int = 0) -> dict:
    """Keyword arguments of build_run_dataset for a run with ``nt`` samples and NaNs in it."""
    rng = np.random.default_rng(seed)
    ns = len(S)
    eta = rng.uniform(0.0, 0.15, size=(nt, ns, 2))
    if nt:
        eta[0, 1, 0] = np.nan  # a dry band
        eta[-1, 4, 1] = np.nan
    series = {
        "surface_elevation": eta,
        "crown_wetted": (eta[..., 1] > 0.1).astype(float),
        "gauge_depth": rng.uniform(0.08, 0.1, nt),
        "inflow_discharge": rng.uniform(0.02, 0.025, nt),
        "outflow_discharge": rng.uniform(0.0, 0.025, nt),
        "specific_energy": rng.uniform(0.1, 0.3, (nt, ns)),
        "active_particles": np.arange(1000, 1000 + nt),
        "leaked_particles": np.arange(nt),
        "max_density_deviation": rng.uniform(0.0, 0.02, nt),
    }
    means = {"mean_surface_elevation": np.where(np.arange(ns)[:, None] == 2, np.nan, 0.1 * np.ones((ns, 2))),
             "mean_specific_energy": np.linspace(0.2, 0.25, ns)}
    results = {"flow_class": 1, "beta": 37.5, "xi": 0.12, "cv_rmse": math.nan, "steady_from": 0.4,
               "gauge_depth_mean": 0.09, "discharge_mean": 0.0224}
    attrs = {"run_id": "0123456789ab", "parameters": PARAMETERS, "status": "complete",
             "classification_evidence": {"crown_contact_deg": [37.5, 60.0]},
             "wall_time_s": 12.5, "steps": 500, "particles": 2000, "particle_steps": 1_000_000,
             "simulated_time_s": 1.0}
    return {"time": 0.01 * np.arange(nt), "s": S, "theta_deg": THETA, "section_kind": KINDS,
            "series": series, "means": means, "results": results, "attrs": attrs}


def early_failure_inputs(nt: int) -> dict:
    """A run that blew up after ``nt`` samples: only the surface series, NaN results."""
    kw = run_inputs(nt)
    kw["series"] = {"surface_elevation": kw["series"]["surface_elevation"]}
    kw["means"] = {}
    kw["results"] = {"flow_class": 3, **{name: math.nan for name in rf.FLOAT_RESULTS}}
    kw["attrs"].update(failure_reason="density out of range at t = 0.004 s", wall_time_s=0.3,
                       steps=7, particle_steps=14000, simulated_time_s=0.004)
    return kw


@pytest.fixture
def ds() -> xr.Dataset:
    return build_run_dataset(**run_inputs())


# --------------------------------------------------------------------------- building


def test_layout_follows_schema(ds):
    assert dict(ds.sizes) == {"time": 4, "section": 5, "side": 2}
    assert ds["surface_elevation"].dims == ("time", "section", "side")
    assert ds["specific_energy"].dims == ("time", "section")
    assert ds["gauge_depth"].dims == ("time",)
    assert ds["mean_surface_elevation"].dims == ("section", "side")
    for name in rf.RESULTS:
        assert ds[name].dims == ()
    assert ds["flow_class"].dtype == np.int8
    assert list(ds["side"].values) == list(SIDES)
    assert list(ds["section_kind"].values) == KINDS
    assert list(ds["section"].values) == [0, 1, 2, 3, 4]
    assert np.array_equal(ds["theta"].values, THETA, equal_nan=True)
    assert set(REQUIRED_VARIABLES) <= set(ds.variables)


def test_every_variable_has_units_and_long_name(ds):
    for name, var in ds.variables.items():
        assert var.attrs.get("units"), f"{name} has no units"
        assert var.attrs.get("long_name"), f"{name} has no long_name"
    assert ds["theta"].attrs["units"] == "degree"
    assert ds["beta"].attrs["units"] == "degree"
    assert ds["inflow_discharge"].attrs["units"] == "m3 s-1"
    assert ds["time"].attrs["units"] == "s"


def test_flow_class_cf_flags(ds):
    attrs = ds["flow_class"].attrs
    assert attrs["flag_values"].dtype == ds["flow_class"].dtype
    assert attrs["flag_values"].tolist() == [0, 1, 2, 3, 4]
    assert attrs["flag_meanings"].split() == list(FLOW_CLASSES)
    # inconclusive came last, so the values in files written before it keep their meaning
    assert FLOW_CLASSES == ("no_turning", "helical", "choking", "unstable", "inconclusive")
    assert FLOW_CLASSES[int(ds["flow_class"])] == "helical"


def test_global_attributes_filled(ds):
    a = ds.attrs
    assert a["Conventions"] == "CF-1.10, ACDD-1.3"
    assert a["run_id"] == "0123456789ab" and a["status"] == "complete" and a["failure_reason"] == ""
    created = dt.datetime.strptime(a["date_created"], "%Y-%m-%dT%H:%M:%SZ")
    assert abs((dt.datetime.now(dt.timezone.utc).replace(tzinfo=None) - created).total_seconds()) < 300
    assert json.loads(a["parameters"]) == PARAMETERS
    assert json.loads(a["classification_evidence"]) == {"crown_contact_deg": [37.5, 60.0]}
    for name in ("title", "summary", "history", "sphflow_version", "numba_version", "numpy_version",
                 "xarray_version"):
        assert isinstance(a[name], str) and a[name], name
    assert "pipe_bend" in a["summary"]
    assert a["numpy_version"] == np.__version__
    assert a["git_commit"] == "unknown" or re.fullmatch(r"[0-9a-f]{40}", a["git_commit"])
    assert a["particle_steps_per_second"] == pytest.approx(1_000_000 / 12.5)


def test_caller_attributes_win_over_defaults():
    kw = run_inputs()
    kw["attrs"].update(title="calibration case", git_commit="abc", scene_note="extra")
    a = build_run_dataset(**kw).attrs
    assert a["title"] == "calibration case" and a["git_commit"] == "abc" and a["scene_note"] == "extra"


def test_git_commit_unknown_outside_a_checkout(tmp_path, monkeypatch):
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path.parent))
    assert rf.git_commit(str(tmp_path)) == "unknown"


def test_missing_optional_series_are_nan_and_marked():
    kw = run_inputs()
    del kw["series"]["gauge_depth"]
    ds = build_run_dataset(**kw)
    assert ds["gauge_depth"].shape == (4,) and np.isnan(ds["gauge_depth"]).all()
    assert "not measured" in ds["gauge_depth"].attrs["comment"]
    assert "comment" not in ds["inflow_discharge"].attrs


@pytest.mark.parametrize("change, words", [
    (lambda kw: kw["series"].update(surface_elevation=np.zeros((4, 5))),
     ["surface_elevation", "(4, 5)", "time=4, section=5, side=2"]),
    (lambda kw: kw["series"].update(gauge_depth=np.zeros(3)), ["gauge_depth", "(3,)", "time=4"]),
    (lambda kw: kw["means"].update(mean_specific_energy=np.zeros((5, 2))), ["mean_specific_energy", "(5, 2)"]),
    (lambda kw: kw["series"].pop("surface_elevation"), ["missing", "surface_elevation"]),
    (lambda kw: kw["series"].update(surface_elev=np.zeros(4)), ["unknown", "surface_elev"]),
    (lambda kw: kw["results"].update(flow_class=5), ["flow_class", "0..4"]),
    (lambda kw: kw["results"].update(flow_class=math.nan), ["flow_class"]),
    (lambda kw: kw["results"].pop("flow_class"), ["flow_class"]),
    (lambda kw: kw["results"].update(beta="steep"), ["beta"]),
    (lambda kw: kw["results"].update(bta=3.0), ["unknown", "bta"]),
    (lambda kw: kw.update(section_kind=["gauge", "upstream", "bend", "bent", "downstream"]), ["bent"]),
    (lambda kw: kw.update(theta_deg=[math.nan, 10.0, 0.0, 45.0, math.nan]), ["NaN outside the bend", "[1]"]),
    (lambda kw: kw.update(theta_deg=[math.nan, math.nan, 0.0, math.nan, math.nan]), ["finite", "[3]"]),
    (lambda kw: kw.update(s=[-0.6, -0.3, 0.2, 0.0, 0.5]), ["increasing", "[2]"]),
    (lambda kw: kw.update(theta_deg=THETA[:4]), ["theta_deg", "(4,)", "section=5"]),
    (lambda kw: kw.update(time=[0.0, 0.02, 0.01, 0.03]), ["time", "increasing"]),
    (lambda kw: kw["attrs"].pop("run_id"), ["run_id"]),
    (lambda kw: kw["attrs"].update(status="done"), ["status", "done"]),
    (lambda kw: kw["attrs"].update(status="failed"), ["failure_reason"]),
    (lambda kw: kw["attrs"].update(steps=2.5), ["steps"]),
    (lambda kw: kw["attrs"].update(parameters="{not json"), ["parameters", "JSON"]),
    (lambda kw: kw["attrs"].update(converged=True), ["converged"]),
])
def test_bad_input_raises_clear_error(change, words):
    kw = run_inputs()
    change(kw)
    with pytest.raises(ValueError) as info:
        build_run_dataset(**kw)
    for word in words:
        assert word in str(info.value), (word, str(info.value))


# --------------------------------------------------------------------------- files


def test_round_trip_is_identical(ds, tmp_path):
    path = write_run_file(ds, tmp_path / "runs" / "0123456789ab.nc")
    assert path == tmp_path / "runs" / "0123456789ab.nc"
    back = read_run_file(path)
    xr.testing.assert_identical(back, ds)
    for name in ds.variables:
        assert np.array_equal(np.isnan(back[name].values), np.isnan(ds[name].values)) \
            if ds[name].dtype.kind == "f" else True
    assert np.isnan(back["surface_elevation"].values[0, 1, 0])
    assert np.isnan(back["cv_rmse"].values)
    assert back["section_kind"].values.tolist() == KINDS
    assert back["side"].values.tolist() == list(SIDES)
    assert back["time"].dtype == np.float64  # "s" units must not be decoded as timedelta
    assert back["flow_class"].dtype == np.int8
    assert back["flow_class"].attrs["flag_values"].tolist() == [0, 1, 2, 3, 4]


def test_float_variables_are_compressed(ds, tmp_path):
    path = write_run_file(ds, tmp_path / "run.nc")
    with netCDF4.Dataset(path) as nc:
        checked = 0
        for name, var in nc.variables.items():
            if var.dtype is not str and np.dtype(var.dtype).kind == "f" and var.ndim > 0:
                filters = var.filters()
                assert filters["zlib"] and filters["complevel"] == 4, (name, filters)
                checked += 1
        assert checked >= 12
        assert "_FillValue" not in nc["time"].ncattrs()  # CF: no missing values in a dimension coordinate
        assert nc.data_model == "NETCDF4"
    back = read_run_file(path)
    assert back["surface_elevation"].encoding["zlib"] is True
    assert back["surface_elevation"].encoding["complevel"] == 4


@pytest.mark.parametrize("nt", [0, 1])
def test_early_failure_run_writes_and_reads(tmp_path, nt):
    ds = build_run_dataset(**early_failure_inputs(nt))
    path = write_run_file(ds, tmp_path / f"fail{nt}.nc")
    back = read_run_file(path)
    xr.testing.assert_identical(back, ds)
    assert back.sizes["time"] == nt
    assert int(back["flow_class"]) == 3
    assert all(np.isnan(back[name].values) for name in rf.FLOAT_RESULTS)
    assert back.attrs["failure_reason"].startswith("density out of range")
    assert np.isnan(back["mean_specific_energy"]).all()
    assert run_file_status(path) == ("complete", "")


def test_read_leaves_no_open_handle(ds, tmp_path):
    path = write_run_file(ds, tmp_path / "run.nc")
    read_run_file(path)
    if os.path.isdir("/proc/self/fd"):
        open_files = []
        for fd in os.listdir("/proc/self/fd"):
            try:
                open_files.append(os.readlink(f"/proc/self/fd/{fd}"))
            except OSError:
                pass
        assert str(path) not in open_files
    kw = run_inputs()
    kw["results"]["xi"] = 0.5
    write_run_file(build_run_dataset(**kw), path)  # replace under the same name
    assert float(read_run_file(path)["xi"]) == 0.5


def test_temporary_name_is_hidden_and_in_the_same_folder(ds, tmp_path, monkeypatch):
    seen = []
    real_replace = os.replace

    def spy(src, dst):
        seen.append((Path(src), Path(dst)))
        real_replace(src, dst)

    monkeypatch.setattr(rf.os, "replace", spy)
    write_run_file(ds, tmp_path / "run.nc")
    (src, dst), = seen
    assert src.parent == dst.parent == tmp_path
    assert src.name.startswith(".") and src.name.endswith(".tmp")
    assert dst.name == "run.nc"


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


@pytest.mark.parametrize("stage", ["write", "fsync", "replace"])
def test_failed_write_leaves_previous_file_untouched(ds, tmp_path, monkeypatch, stage):
    path = write_run_file(ds, tmp_path / "run.nc")
    before = path.read_bytes()
    real_to_netcdf = xr.Dataset.to_netcdf

    def half_written(self, target, *args, **kwargs):
        real_to_netcdf(self, target, *args, **kwargs)
        with open(target, "r+b") as handle:
            handle.truncate(os.path.getsize(target) // 2)
        raise OSError("No space left on device")

    def fail(*args, **kwargs):
        raise OSError(f"simulated failure in {stage}")

    if stage == "write":
        monkeypatch.setattr(xr.Dataset, "to_netcdf", half_written)
    else:
        monkeypatch.setattr(rf.os, stage, fail)
    kw = run_inputs(seed=1)
    with pytest.raises(OSError):
        write_run_file(build_run_dataset(**kw), path)
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert _leftovers(tmp_path) == []
    assert run_file_status(path) == ("complete", "")


def test_write_refuses_dataset_without_required_variables(ds, tmp_path):
    with pytest.raises(ValueError, match="xi"):
        write_run_file(ds.drop_vars("xi"), tmp_path / "run.nc")
    assert not (tmp_path / "run.nc").exists()


# --------------------------------------------------------------------------- status


def test_status_complete(ds, tmp_path):
    assert run_file_status(write_run_file(ds, tmp_path / "run.nc")) == ("complete", "")


def test_status_missing(tmp_path):
    state, reason = run_file_status(tmp_path / "nope.nc")
    assert state == "missing" and "nope.nc" in reason


def test_status_garbage_bytes(tmp_path):
    path = tmp_path / "garbage.nc"
    path.write_bytes(b"\x89HDF\r\n\x1a\n" + os.urandom(256))
    state, reason = run_file_status(path)
    assert state == "corrupt" and reason


def test_status_empty_and_directory(tmp_path):
    (tmp_path / "empty.nc").write_bytes(b"")
    assert run_file_status(tmp_path / "empty.nc")[0] == "corrupt"
    (tmp_path / "dir.nc").mkdir()
    assert run_file_status(tmp_path / "dir.nc")[0] == "corrupt"


def test_status_truncated_file(ds, tmp_path):
    path = write_run_file(ds, tmp_path / "run.nc")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    state, reason = run_file_status(path)
    assert state == "corrupt" and reason


def test_status_missing_variable(ds, tmp_path):
    path = tmp_path / "run.nc"
    ds.drop_vars("beta").to_netcdf(path, engine="netcdf4")
    state, reason = run_file_status(path)
    assert state == "corrupt" and "beta" in reason


@pytest.mark.parametrize("status", ["failed", None])
def test_status_not_complete(tmp_path, status):
    kw = run_inputs()
    path = tmp_path / "run.nc"
    if status == "failed":
        kw["attrs"].update(status="failed", failure_reason="worker killed (out of memory)")
        write_run_file(build_run_dataset(**kw), path)
    else:
        ds = build_run_dataset(**kw)
        del ds.attrs["status"]
        ds.to_netcdf(path, engine="netcdf4")
    state, reason = run_file_status(path)
    assert state == "corrupt"
    assert "not 'complete'" in reason
    if status == "failed":
        assert "'failed'" in reason and "out of memory" in reason


def test_constants():
    assert SECTION_KINDS == ("gauge", "upstream", "bend", "downstream")
    assert SIDES == ("inner", "outer")
    assert FLOW_CLASSES == ("no_turning", "helical", "choking", "unstable", "inconclusive")
    assert set(REQUIRED_VARIABLES) == {"time", "surface_elevation", "flow_class", "beta", "xi"}
