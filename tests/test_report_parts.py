"""Report building blocks on small inputs: Pareto front, CV(RMSE) and its reference, onset
boundary, tables with missing values, stability outcomes, inflow snapshots, the CLI's errors."""

import argparse
import math

import numpy as np
import pandas as pd
import pytest

from sphflow.report import cli
from sphflow.report.accuracy import cv_rmse, cv_rmse_against, study_accuracy
from sphflow.report.collect import ResultsError, find_study_folders, load_study_results
from sphflow.report.cost_accuracy import pareto_front
from sphflow.report.figures import plt
from sphflow.report.inflow import SnapshotError, load_snapshot, plot_inflow_snapshot
from sphflow.report.onset_map import onset_boundary
from sphflow.report.profiles import plot_profile, read_reference_profile, reference_profile_path
from sphflow.report.sensitivity import one_at_a_time, sensitivity_figure, sensitivity_table
from sphflow.report.stability import combinations, outcome, reference_setting, setting_labels
from sphflow.report.tables import Column, Table, to_latex, to_markdown
from test_report_synthetic import (BEND_THETA, parameters, write_calibration_study, write_snapshots,
                                   write_study, _row)


def test_pareto_front_keeps_only_undominated_points():
    cost = [10, 20, 30, 40, 25, np.nan, 5]
    error = [5, 3, 1, 1, 4, 0, np.nan]
    # (40, 1) is dominated by (30, 1); (25, 4) by (20, 3); NaN points never count
    assert pareto_front(cost, error).tolist() == [True, True, True, False, False, False, False]
    assert pareto_front([1, 1], [2, 2]).tolist() == [True, True]  # equal points both stay
    assert pareto_front([], []).tolist() == []


def test_cv_rmse_is_seed_equation_13():
    z_ref = np.arange(1.0, 9.0)
    z = z_ref + np.array([1, -1] * 4)
    assert cv_rmse(z, z_ref) == pytest.approx(1.0 / 4.5)  # sqrt(8/8) / (36/8)
    assert math.isnan(cv_rmse(z[:7], z_ref))
    assert math.isnan(cv_rmse(np.r_[z[:7], np.nan], z_ref))
    # Eq. 13 sums over the reference's points: the run's profile is read there (linear in theta)
    run_z = 1.0 + BEND_THETA / 20.0
    ref_theta, ref_z = np.array([10.0, 30.0]), np.array([1.0, 3.0])
    value, why = cv_rmse_against(BEND_THETA, run_z, ref_theta, ref_z)
    assert why == "" and value == pytest.approx(cv_rmse(1.0 + ref_theta / 20.0, ref_z))  # [1.5, 2.5] vs [1, 3]
    value, why = cv_rmse_against(BEND_THETA, run_z, np.array([0.0, 30.0]), ref_z)  # 0 deg is before the first section
    assert math.isnan(value) and "beyond the run's sections" in why
    gap = run_z.copy()
    gap[3] = np.nan  # a dry section between the two reference points is not bridged
    value, why = cv_rmse_against(BEND_THETA, gap, np.array([20.0, 30.0]), ref_z)
    assert math.isnan(value) and "missing" in why


def test_finest_run_is_the_reference_without_measurement(tmp_path):
    study = load_study_results(write_calibration_study(tmp_path / "cal"))
    acc = study_accuracy(study)
    assert acc.cv["cal00"] == 0.0 and acc.source["cal00"].startswith("reference run")
    assert acc.cv["cal03"] > acc.cv["cal02"] > acc.cv["cal01"] > 0  # coarser -> further from the finest
    assert "the finest complete run (Δp0 = 3.5 mm" in acc.caption() and "cal00" in acc.caption()
    assert acc.reference_runs() == {"cal00"}
    table = sensitivity_table(study, "numerics.dp", acc)
    assert [r["dp_mm"] for r in table.rows] == pytest.approx([3.5, 4.5, 6.0, 7.0])
    assert "the finest complete run (Δp0 = 3.5 mm" in table.caption
    assert list(one_at_a_time(study, "numerics.alpha")["numerics.alpha"]) == [0.0, 0.01, 0.1, 0.2]


def test_an_alpha_study_at_one_spacing_is_measured_against_its_smallest_alpha(tmp_path):
    case = "calibration"
    rows = [_row(f"a{k}", parameters(alpha=alpha, dp=0.0045), 1, 22.0, 0.1, case, wobble=wobble)
            for k, (alpha, wobble) in enumerate(((0.0, 0.0), (0.1, 0.03), (0.2, 0.06)))]
    study = load_study_results(write_study(tmp_path / "alpha", "alpha", rows, ["numerics.alpha"], parameters()))
    acc = study_accuracy(study)
    assert acc.cv["a0"] == 0.0 and acc.cv["a2"] > acc.cv["a1"] > 0
    assert "α = 0 at the same spacing (Δp0 = 4.5 mm, run a0)" in acc.caption()
    assert "finest" not in acc.caption()  # the runs do not differ in spacing
    assert acc.source["a1"] == "computed vs the α = 0 run" and acc.reference_runs() == {"a0"}
    single = [_row("s0", parameters(dp=0.0045), 1, 22.0, 0.1, case)]
    acc = study_accuracy(load_study_results(write_study(tmp_path / "one", "one", single, ["numerics.dp"], parameters())))
    assert np.isnan(acc.cv["s0"]) and "a single run" in acc.reason["s0"]


def test_measurement_reference_is_named_and_used(tmp_path):
    csv = tmp_path / "measured_inner.csv"
    pd.DataFrame({"theta_deg": [10.0, 35.0], "z_m": [0.08, 0.08]}).to_csv(csv, index=False)
    attrs = {"reference": "measurement (Kolarevic et al. 2015, inner wall)", "reference_profile": str(csv)}
    case = "calibration"
    rows = [_row("m0", parameters(dp=0.0045), 1, 22.0, 0.1, case, cv=0.085, attrs=attrs),
            _row("m1", parameters(dp=0.006), 1, 25.0, 0.1, case, attrs=attrs)]
    study = load_study_results(write_study(tmp_path / "meas", "meas", rows, ["numerics.dp"], parameters()))
    acc = study_accuracy(study)
    assert acc.cv["m0"] == pytest.approx(0.085) and acc.source["m0"] == "stored"
    assert np.isfinite(acc.cv["m1"]) and acc.source["m1"] == "computed vs measured profile CSV"
    assert acc.caption().startswith("Reference profile: measurement")
    assert "finest run" not in acc.caption()
    ds = study.datasets["m1"]
    reference = read_reference_profile(reference_profile_path(ds, study.table.loc["m1", "path"], study.folder))
    fig, ax = plt.subplots()
    assert plot_profile(ax, ds, "m1", reference, diameter=0.15, beta=25.0)
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert lines["measured inner wall"].get_ydata().tolist() == [0.08, 0.08]
    assert len(lines["SPH inner wall"].get_xdata()) == 8 and len(lines["SPH outer wall"].get_xdata()) == 8
    plt.close(fig)


def test_a_negative_loss_coefficient_is_called_a_numerical_error_in_the_table(tmp_path):
    case = "calibration"
    rows = [_row("n0", parameters(dp=0.0045), 1, 22.5, 0.12, case), _row("n1", parameters(dp=0.006), 1, 25.0, -0.3, case)]
    study = load_study_results(write_study(tmp_path / "neg", "neg", rows, ["numerics.dp"], parameters()))
    table = sensitivity_table(study, "numerics.dp", study_accuracy(study))
    flagged = [note for note in table.notes if "gained head" in note]
    assert len(flagged) == 1 and "n1" in flagged[0] and "n0" not in flagged[0]
    assert "gained head" in to_markdown(table)
    assert not any("not resolved" in note for note in table.notes)  # files without a standard error


def test_the_table_gives_xis_interval_and_tells_an_unresolved_loss_from_a_gain(tmp_path):
    from sphflow.diagnostics.loss import XI_T95

    case = "calibration"
    rows = [_row("r0", parameters(dp=0.0045), 1, 22.5, 0.12, case, xi_std_error=0.01),
            _row("r1", parameters(dp=0.006), 1, 25.0, -0.3, case, xi_std_error=0.01),
            _row("r2", parameters(dp=0.007), 1, 25.0, -0.0028, case, xi_std_error=0.0066)]
    study = load_study_results(write_study(tmp_path / "ci", "ci", rows, ["numerics.dp"], parameters()))
    table = sensitivity_table(study, "numerics.dp", study_accuracy(study))
    assert [r["xi_ci95"] for r in table.rows] == pytest.approx([XI_T95 * 0.01, XI_T95 * 0.01, XI_T95 * 0.0066])
    (gained,) = [note for note in table.notes if "gained head" in note]
    (unresolved,) = [note for note in table.notes if "not resolved" in note]
    assert "r1" in gained and "r2" not in gained and "r0" not in gained
    assert "r2" in unresolved and "r1" not in unresolved and "r0" not in unresolved
    assert "ξ ± (95%)" in to_markdown(table)
    figure = sensitivity_figure(study, "numerics.dp", "xi", tmp_path / "figures")
    assert "95% confidence intervals" in figure.caption
    older = [_row(f"o{k}", parameters(dp=dp), 1, 22.5, 0.12, case) for k, dp in enumerate((0.0045, 0.006))]
    older_study = load_study_results(write_study(tmp_path / "old", "old", older, ["numerics.dp"], parameters()))
    plain = sensitivity_figure(older_study, "numerics.dp", "xi", tmp_path / "figures_old")
    assert "confidence" not in plain.caption  # a file without a standard error draws no bar


def test_onset_boundary_is_the_midpoint_where_both_classes_exist():
    b = onset_boundary([0.4, 0.4, 0.4, 0.6, 0.6, 0.7], [2.0, 2.5, 3.5, 1.8, 2.4, 2.0],
                       ["no_turning", "no_turning", "helical", "no_turning", "helical", "helical"])
    assert b["h0_over_D"].tolist() == [0.4, 0.6]  # 0.7 has no no-turning run
    assert b["fr0_onset"].tolist() == pytest.approx([3.0, 2.1])
    assert not b["overlap"].any()
    b = onset_boundary([0.5, 0.5], [3.0, 2.0], ["no_turning", "helical"])
    assert b["overlap"].tolist() == [True] and b["fr0_onset"].tolist() == [2.5]


def test_tables_show_missing_values_as_a_dash_with_a_note(tmp_path):
    table = Table("t", "α and β_x test 50%", [Column("a", "α", r"$\alpha$", ".2f"), Column("b", "β [°]"),
                                               Column("why", "reason", empty="")],
                  [{"a": 0.1, "b": float("nan"), "why": ""}, {"a": None, "b": "x_y", "why": "no run"}])
    md, tex = to_markdown(table), to_latex(table)
    for text in (md, tex):
        assert "nan" not in text.lower() and "None" not in text
    assert "| 0.10 | – |  |" in md and "– marks a value that is missing" in md
    assert r"x\_y" in tex and r"50\%" in tex and "--" in tex and r"$\beta$ [$^\circ$]" in tex


def test_stability_outcomes_and_combinations():
    runs = pd.DataFrame({
        "status": ["complete", "complete", "failed", "complete"], "flow_class": [1, 3, np.nan, 0],
        "failure_reason": ["", "density blow-up", "worker died", ""],
        "numerics.alpha": [0.0, 0.0, 0.0, 0.1], "numerics.shepard_every": [35, 0, 35, 35]})
    assert [outcome(r) for r in runs.to_dict("records")] == ["stable", "unstable", "failed", "stable"]
    combos = combinations(runs)
    reference = reference_setting(combos)
    assert (reference["numerics.alpha"], reference["numerics.shepard_every"]) == ("0", "35")
    assert setting_labels(combos, reference) == ["baseline", "Shepard every = 0 steps", "α = 0.1"]
    combos = combos.set_index(["numerics.alpha", "numerics.shepard_every"])
    assert combos.loc[("0", "35"), ["stable", "failed", "runs"]].tolist() == [1, 1, 2]
    assert combos.loc[("0", "0"), "reasons"] == "density blow-up"
    assert combos.loc[("0", "35"), "fluid.sound_speed"] == "–"  # not in these runs' parameters
    # one-at-a-time settings, one run each: the baseline is each parameter's most common value
    one_each = pd.DataFrame({"status": ["complete"] * 3, "flow_class": [1, 1, 1], "failure_reason": [""] * 3,
                             "numerics.courant": [0.3, 0.9, 0.3], "fluid.sound_speed": [15.0, 30.0, 30.0]})
    one_combos = combinations(one_each)
    assert setting_labels(one_combos, reference_setting(one_combos)) == ["c0 = 15 m/s", "Courant = 0.9", "baseline"]
    # no steady_from column: every stable run counts as never steady, never as steady
    assert combos.loc[("0", "35"), ["not_steady", "classes"]].tolist() == [1, "helical"]
    runs["steady_from"] = [np.nan, np.nan, np.nan, 0.6]
    runs.loc[3, "numerics.alpha"] = 0.0
    runs.loc[3, "numerics.shepard_every"] = 35  # now three runs share the baseline setting
    combos = combinations(runs).set_index(["numerics.alpha", "numerics.shepard_every"])
    assert combos.loc[("0", "35"), ["runs", "stable", "not_steady", "classes"]].tolist() == \
        [3, 2, 1, "no_turning, helical"]


def test_inflow_snapshots_load_and_plot(tmp_path):
    write_snapshots(tmp_path)
    snap = load_snapshot(tmp_path / "inflow_snapshot_dz2.npz")
    assert snap["delta_z_over_dp"] == 2.0 and snap["time"] == 0.5 and snap["kind"].dtype == np.int8
    fig, ax = plt.subplots()
    plot_inflow_snapshot(ax, snap["x"], snap["z"], snap["kind"], "δz = 2Δp0")
    assert [c.get_label() for c in ax.collections] == ["fluid", "wall", "buffer"]
    assert [len(c.get_offsets()) for c in ax.collections] == [300, 60, 60]
    plt.close(fig)
    np.savez(tmp_path / "inflow_snapshot_bad.npz", x=[0.0], z=[0.0])
    with pytest.raises(SnapshotError, match="missing array.*kind"):
        load_snapshot(tmp_path / "inflow_snapshot_bad.npz")


def test_missing_or_empty_results_name_the_folder(tmp_path, capsys):
    with pytest.raises(ResultsError, match=str(tmp_path / "nope")):
        find_study_folders(tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ResultsError, match="holds no study"):
        find_study_folders(tmp_path / "empty")
    (tmp_path / "hollow" / "runs").mkdir(parents=True)
    with pytest.raises(ResultsError, match="hollow.*nothing to report"):
        load_study_results(tmp_path / "hollow")

    parser = argparse.ArgumentParser(prog="sphflow")
    cli.add_subcommand(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["report", str(tmp_path / "empty"), "--out", str(tmp_path / "out")])
    assert args.func(args) == 2
    err = capsys.readouterr().err
    assert "sphflow report: error:" in err and str(tmp_path / "empty") in err
    assert not (tmp_path / "out").exists()


def test_report_subcommand_passes_its_arguments(tmp_path, monkeypatch, capsys):
    seen = {}

    def fake_build(results_dir, out_dir=None, curves_dir=None, root=None):
        seen.update(results=results_dir, out=out_dir, curves=curves_dir)
        return tmp_path / "out" / "report.html"

    monkeypatch.setattr("sphflow.report.build.build_report", fake_build)
    parser = argparse.ArgumentParser(prog="sphflow")
    cli.add_subcommand(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["report", "results/x", "--out", str(tmp_path / "out")])
    assert args.func(args) == 0
    assert seen == {"results": "results/x", "out": str(tmp_path / "out"), "curves": None}
    assert "wrote" in capsys.readouterr().out
    args = parser.parse_args(["report", "results/x", "--curves", str(tmp_path / "no_curves")])
    assert args.func(args) == 2 and "limit-curve folder does not exist" in capsys.readouterr().err


def test_the_dry_arc_table_sets_runs_at_two_spacings_side_by_side_in_millimetres():
    # Two runs with known dry arcs (in dp, constant over the window except one outlier sample,
    # which the median ignores); the table gives dp x arc in mm per bend section, and leaves
    # out a run without a steady window.
    import json

    import xarray as xr

    from sphflow.report.wave_angle import dry_arc_table

    theta = np.array([np.nan, 0.0, 22.5, 45.0])
    kind = np.array(["gauge", "bend", "bend", "bend"])

    def run(dp, arcs_dp, steady=True):
        series = np.tile(np.asarray(arcs_dp, float), (5, 1))
        series[2] = 99.0  # one odd sample in the window
        evidence = {"steady": steady, "window_samples": [0, 5]}
        return xr.Dataset({"dry_arc_dp": (("time", "section"), series)},
                          coords={"theta": ("section", theta), "section_kind": ("section", kind)},
                          attrs={"classification_evidence": json.dumps(evidence)})

    runs = [("a", "dp = 7 mm", run(0.007, [30.0, 28.0, 20.0, 10.0]), 0.15, 0.007),
            ("b", "dp = 4.5 mm", run(0.0045, [45.0, 44.0, 30.0, 2.0]), 0.15, 0.0045),
            ("c", "not steady", run(0.0045, [1.0, 1.0, 1.0, 1.0], steady=False), 0.15, 0.0045)]
    table = dry_arc_table("s", runs)
    assert [c.header for c in table.columns] == ["θ [°]", "dp = 7 mm (a) [mm]", "dp = 4.5 mm (b) [mm]"]
    assert [r["theta"] for r in table.rows] == [0.0, 22.5, 45.0]  # bend sections only
    assert [r["run0"] for r in table.rows] == pytest.approx([196.0, 140.0, 70.0])
    assert [r["run1"] for r in table.rows] == pytest.approx([198.0, 135.0, 9.0])
