"""pipelines/compare_cases.py on kept run files: a run agrees with itself exactly, and two runs
that really differ (the calibration case at 7 and 4.5 mm) are told apart by the checks that
their kept results say differ, and only by those."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from pipeline_scripts import load_pipeline_script

from sphflow.io.runfile import read_run_file
from sphflow.study.spec import load_study

REPO = Path(__file__).resolve().parents[1]


def compare_cases():
    return load_pipeline_script("compare_cases")


@pytest.fixture(scope="module")
def kept():
    study = load_study(REPO / "studies" / "sensitivity_dp_delta_z_1p5dp.toml")
    runs = {spec.label: spec for spec in study.runs}
    folder = REPO / "results" / "sensitivity_dp_delta_z_1p5dp" / "runs"
    data = {label: read_run_file(folder / f"{runs[label].run_id}.nc") for label in ("dp/dp=0.0045", "dp/dp=0.007")}
    return study, runs, data


def test_a_run_agrees_with_itself(kept):
    module = compare_cases()
    _, runs, data = kept
    label = "dp/dp=0.007"
    row, table = module.compare_pair(label, runs[label], data[label], label, runs[label], data[label], 1.0)
    assert row["agrees"], row["failed"]
    assert row["outer_worst_dp"] == 0.0 and row["inner_worst_dp"] == 0.0
    assert row["beta_crown_sections"] == 0.0 and row["beta_invert_sections"] == 0.0  # both NaN counts as equal
    assert len(table) == 19  # 0 to 45 deg every 2.5 deg


def test_two_spacings_differ_where_their_results_do(kept):
    module = compare_cases()
    _, runs, data = kept
    row, _ = module.compare_pair("dp/dp=0.007", runs["dp/dp=0.007"], data["dp/dp=0.007"],
                                 "dp/dp=0.0045", runs["dp/dp=0.0045"], data["dp/dp=0.0045"], 1.0)
    # the kept results (results/README.md): beta_crown 20 against 17.5 deg (one section, allowed),
    # gauge 0.0869 against 0.0919 m (5.6% of h0 apart, over the 2% tolerance), the inner wall
    # several dp apart where the wave comes down
    assert row["beta_crown_sections"] == pytest.approx(1.0)
    assert row["gauge_difference_rel"] == pytest.approx(abs(0.0869 - 0.0919) / 0.09, abs=0.002)
    assert row["inner_worst_dp"] > 3.0
    failed = set(row["failed"].split("; "))
    assert failed == {"walls within 1 dp", "gauge within its tolerance"}


def test_pairs_by_a_varied_parameter(kept):
    module = compare_cases()
    study, _, _ = kept
    expected = sorted((label, "dp/dp=0.0045") for label in ("dp/dp=0.006", "dp/dp=0.007"))
    assert sorted(module.pairs(study, None, "numerics.dp", 0.0045)) == expected
    assert sorted(module.pairs(study, None, "numerics.dp", "0.0045")) == expected  # as the command line gives it
    assert module.parse_value("false") is False and module.parse_value("upstream") == "upstream"
    assert not module.same_value(False, 0) and module.same_value(0.0045, 0.0045000000000001)
    with pytest.raises(SystemExit, match="is not a case"):
        module.pairs(study, "nope", None, None)


def test_a_run_never_steady_is_compared_only_when_asked_and_then_as_an_estimate():
    module = compare_cases()
    study = load_study(REPO / "studies" / "scene_length_7mm.toml")
    runs = {spec.label: spec for spec in study.runs}
    shortened = read_run_file(REPO / "results" / "sensitivity_dp_delta_z_1p5dp" / "runs" / f"{runs['shortened'].run_id}.nc")
    full = read_run_file(REPO / "results" / "scene_length_7mm" / "runs" / f"{runs['full'].run_id}.nc")
    plain, _ = module.compare_pair("shortened", runs["shortened"], shortened, "full", runs["full"], full, 1.0)
    assert not plain["agrees"] and math.isnan(plain["reference_gauge_depth_mean"])
    assert plain["reference_averaged_over"] == "steady window" and plain["averaged_over"] == "steady window"
    estimate, table = module.compare_pair("shortened", runs["shortened"], shortened, "full", runs["full"],
                                          module.as_compared(full, unsteady_last=True), 1.0)
    assert estimate["reference_averaged_over"].startswith("never steady: averaged over the last two 0.2 s windows")
    assert estimate["reference_gauge_depth_mean"] == pytest.approx(0.0900, abs=0.0002)  # results/README.md
    assert estimate["beta_crown_sections"] == 0.0
    assert table["outer_window_noise_dp"].notna().all() and (table["outer_window_noise_dp"] >= 0).all()
