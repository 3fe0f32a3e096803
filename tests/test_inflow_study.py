"""The 2D inflow test as a study: swept, resumed, aggregated and reported like the conduit studies.

The runs are real but coarse (dp = 5 mm, a 0.1 m channel, 0.1 s: about a second each). The
physics asserted is the seed's Fig. 5 finding, which these runs cannot be tuned to: fluid
bounces off the wall at the inflow when the buffer column starts delta_z = dp above the
first wall layer, and far less at 2 dp (measured here 67 against 5 particles; asserted: at
least 3x fewer). The rest is bookkeeping: the run kind, completeness, resume and the report.
"""

from __future__ import annotations

import textwrap

import numpy as np
import pytest
import xarray as xr

from sphflow.cli import main
from sphflow.io.inflow_runfile import build_inflow_dataset
from sphflow.io.runfile import INFLOW_2D, run_file_status, write_run_file
from sphflow.study.resume import read_flow_class
from sphflow.study.spec import StudyError, load_study
from sphflow.run.inflow_2d import InflowResult

SCENE = """
[scene]
name = "channel_2d"
length = 0.1
[numerics]
dp = 0.005
alpha = 0.0
[time]
t_end = 0.1
output_interval = 0.01
"""

STUDY = """
[study]
name = "inflow"
scene = "scenes/channel.toml"
[[grid]]
name = "delta_z"
scene.buffer_offset_dp = [1.0, 2.0]
"""


def sweep(study, out, *extra):
    return main(["sweep", str(study), "--executor", "serial", "--out", str(out), *extra])


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    root = tmp_path_factory.mktemp("inflow_study")
    (root / "scenes").mkdir()
    (root / "scenes" / "channel.toml").write_text(textwrap.dedent(SCENE))
    study = root / "inflow.toml"
    study.write_text(textwrap.dedent(STUDY))
    out = root / "results"
    assert sweep(study, out) == 0
    return study, out


def test_every_run_is_a_complete_inflow_run_file(swept):
    _, out = swept
    paths = sorted((out / "inflow" / "runs").glob("*.nc"))
    assert len(paths) == 2
    for path in paths:
        assert run_file_status(path) == ("complete", "")
        with xr.open_dataset(path) as ds:
            assert ds.attrs["run_kind"] == INFLOW_2D
            assert int(ds["numerically_failed"]) == 0
            assert ds["snapshot_x"].shape == ds["snapshot_kind"].shape and ds.sizes["particle"] > 0
            early, end = ds["snapshot_time"].values  # the front half-way (0.5 length / velocity), the end
            assert early == pytest.approx(0.025, abs=0.011) and end == pytest.approx(0.1, abs=1e-3)
            assert ds["depth"].dims == ("time", "probe") and ds.sizes["probe"] == 3


def test_study_file_holds_the_inflow_results_per_offset_and_shows_the_seed_finding(swept):
    _, out = swept
    with xr.open_dataset(out / "inflow" / "study.nc") as ds:
        assert ds.attrs["run_kind"] == INFLOW_2D and "flow_class" not in ds
        by_offset = ds.swap_dims({"run": "scene__buffer_offset_dp"})
        bouncing = by_offset["mean_bouncing"].sel(scene__buffer_offset_dp=[1.0, 2.0]).values
        depth = by_offset["depth_mid"].values
    assert bouncing[0] > 3.0 * max(bouncing[1], 1.0)
    assert np.all(np.abs(depth - 0.05) < 0.2 * 0.05)  # the 0.05 m column keeps its depth to 20%


def test_rerun_skips_complete_runs_and_redoes_a_corrupt_one(swept, capsys):
    study, out = swept
    paths = sorted((out / "inflow" / "runs").glob("*.nc"))
    capsys.readouterr()
    assert sweep(study, out, "--dry-run") == 0
    printed = capsys.readouterr().out
    assert printed.count("complete (2D inflow test)") == 2
    stamp = paths[1].stat().st_mtime_ns
    paths[0].write_bytes(paths[0].read_bytes()[:200])  # a half-written file
    assert run_file_status(paths[0])[0] == "corrupt"
    assert sweep(study, out) == 0
    assert run_file_status(paths[0]) == ("complete", "")
    assert paths[1].stat().st_mtime_ns == stamp  # the complete one was not touched


def test_report_draws_the_inflow_study_and_no_conduit_section(swept):
    _, out = swept
    assert main(["report", str(out), "--out", str(out / "report")]) == 0
    html = (out / "report" / "report.html").read_text()
    assert (out / "report" / "figures" / "inflow_inflow.png").stat().st_size > 0
    table = (out / "report" / "tables" / "inflow_inflow.md").read_text()
    assert "particles bouncing" in table and table.count("complete") == 2
    assert "No pipe-bend study in the results" in html
    assert not (out / "report" / "figures" / "stability_map.png").exists()


def test_a_numerically_failed_inflow_run_is_a_result(tmp_path):
    result = InflowResult(offset_dp=1.0, dp=0.005, column_depth=0.05, times=np.array([0.0, 0.01]),
                          bouncing=np.array([0.0, 3.0]), depths=np.full((2, 3), 0.05), min_gap_dp=np.array([2.0, 1.5]),
                          snapshot={"x": np.zeros(4), "z": np.zeros(4), "kind": np.zeros(4, np.int8), "time": 0.01},
                          settle_time=0.0, probe_x=np.array([0.025, 0.05, 0.075]), steps=10, particle_steps=40,
                          particles=4, failure="NumericalFailure: velocity blow-up")
    attrs = {"run_id": "abc", "parameters": {}, "status": "complete", "wall_time_s": 1.0, "steps": 10,
             "particles": 4, "particle_steps": 40, "simulated_time_s": 0.01}
    path = write_run_file(build_inflow_dataset(result, attrs, failure=result.failure), tmp_path / "abc.nc")
    assert run_file_status(path) == ("complete", "")
    assert read_flow_class(path) == 3  # unstable: --retry-failed runs it again
    with xr.open_dataset(path) as ds:
        assert int(ds["numerically_failed"]) == 1 and np.isnan(float(ds["mean_bouncing"]))
        assert ds.attrs["failure_reason"] == "NumericalFailure: velocity blow-up"


def test_an_inflow_file_without_its_snapshot_is_not_complete(tmp_path):
    result = InflowResult(offset_dp=2.0, dp=0.005, column_depth=0.05, times=np.array([0.0]), bouncing=np.array([0.0]),
                          depths=np.full((1, 3), 0.05), min_gap_dp=np.array([2.0]),
                          snapshot={"x": np.zeros(2), "z": np.zeros(2), "kind": np.zeros(2, np.int8), "time": 0.0},
                          probe_x=np.array([0.025, 0.05, 0.075]))
    attrs = {"run_id": "abd", "parameters": {}, "status": "complete", "wall_time_s": 1.0, "steps": 1,
             "particles": 2, "particle_steps": 2, "simulated_time_s": 0.0}
    ds = build_inflow_dataset(result, attrs).drop_vars("snapshot_x")
    with pytest.raises(ValueError, match=r"lacks required variable\(s\) \['snapshot_x'\]"):
        write_run_file(ds, tmp_path / "abd.nc")
    ds.to_netcdf(tmp_path / "abd.nc")
    state, reason = run_file_status(tmp_path / "abd.nc")
    assert state == "corrupt" and "snapshot_x" in reason


def test_a_run_too_short_to_measure_is_refused_before_any_compute(tmp_path):
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "channel.toml").write_text(textwrap.dedent(SCENE).replace("t_end = 0.1", "t_end = 0.07"))
    study = tmp_path / "inflow.toml"
    study.write_text(textwrap.dedent(STUDY))
    with pytest.raises(StudyError, match=r"time.t_end = 0.07 s is out of range for scene 'channel_2d': allowed >= "
                                         r"0.08 s \(the test measures once the front has left the channel"):
        load_study(study)
