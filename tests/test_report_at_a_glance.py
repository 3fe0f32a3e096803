"""The report as a hydraulic engineer reads it (issue 20): the reference paper's experiment on the
onset map, limit curves without data out of the legend, upper bounds where the flow was helical
already at the lowest Fr0, honest speed-vs-accuracy charts (the reference run apart, particle-steps
first, hollow markers for unclean wall times), profile panels in the order of the swept parameter
with titles that fit and helical panels that show why, the notice of a study with missing runs,
and the reference paper cited in full."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from sphflow.config import to_dict
from sphflow.data import curve_folder
from sphflow.report.limit_curves import BendGeometry, load_curves
from sphflow.report import build, cost_accuracy, profiles
from sphflow.report.accuracy import study_accuracy
from sphflow.report.collect import load_study_results
from sphflow.report.figures import EXPERIMENT, REFERENCE_PAPER, SavedFigure, new_figure, plt
from sphflow.report.onset_map import (BOUND_STYLE, achieved_inflow, boundary_table, onset_map_figure,
                                      plot_onset_map)
from sphflow.study.spec import load_study as load_spec
from test_report_synthetic import _row, parameters, run_dataset, write_study

PAPER_BEND = BendGeometry(D=0.15, R=0.45, Theta_deg=45.0)
D, G = 0.15, 9.81


def onset_runs(rows):
    """rows: (h0/D, Fr0, class[, achieved gauge depth in m, default h0]) at the paper's bend and numerics."""
    out = []
    for h, fr, cls, *depth in rows:
        q = fr * np.sqrt(G * D * (h * D) ** 4)
        out.append({"h0_over_D": h, "fr0": fr, "flow_class_name": cls, "scene.diameter": D, "fluid.gravity": G,
                    "scene.gauge_tolerance": 0.02, "gauge_depth_mean": depth[0] if depth else h * D,
                    "discharge_mean": q, "gauge_met": np.nan, "numerics.alpha": 0.0, "numerics.dp": 0.015})
    return achieved_inflow(pd.DataFrame(out))


def _capture(monkeypatch, module):
    """Keep the figures ``module`` saves open (drawn, PNG written), so that a test can look at them."""
    kept = []

    def keep(fig, folder, stem, caption):
        folder.mkdir(parents=True, exist_ok=True)
        fig.savefig(folder / f"{stem}.png", dpi=150)
        kept.append((fig, caption))
        return SavedFigure(stem=stem, png=folder / f"{stem}.png", svg=folder / f"{stem}.png", caption=caption)

    monkeypatch.setattr(module, "save_figure", keep)
    return kept


# --------------------------------------------------------------------------- onset map


def test_the_experiment_is_a_measurement_on_the_map_and_curves_without_data_are_not_legend_entries(tmp_path):
    runs = onset_runs([(0.6, 1.2, "no_turning", 0.09), (0.6, 1.6, "helical", 0.09), (0.5, 2.5, "helical")])
    curves = load_curves(curve_folder())
    empty = [c for c in curves if not c.has_data]
    assert empty  # the shipped Hager & Gisonni and Kolarević curves hold no data yet
    fig, ax = new_figure(7.6, 6.4)
    undrawn = []
    plot_onset_map(runs, curves, [PAPER_BEND], ax, undrawn)
    fig.canvas.draw()
    labels = ax.get_legend_handles_labels()[1]
    for curve in empty:
        assert not any(curve.name in label for label in labels)
    assert undrawn == empty
    star = [c for c, lab in zip(ax.collections, [c.get_label() for c in ax.collections])
            if lab.startswith("measured (reference paper's experiment)")]
    assert len(star) == 1 and "β = 22.5°" in star[0].get_label() and "helical" in star[0].get_label()
    np.testing.assert_allclose(star[0].get_offsets(), [[0.6, EXPERIMENT["froude"]]])
    assert EXPERIMENT["froude"] == pytest.approx(2.28, abs=0.005)
    # the legend sits below the axes, inside the figure, and not beside the map
    legend, box = ax.get_legend().get_window_extent(), ax.get_window_extent()
    assert legend.y1 <= box.y0 and legend.x0 >= 0 and legend.x1 <= fig.bbox.width
    assert box.width >= 0.8 * fig.bbox.width
    plt.close(fig)

    saved, _, _ = onset_map_figure(runs, curves, [PAPER_BEND], tmp_path, "Caption.")
    for curve in empty:
        assert f"{curve.name} (" in saved.caption and curve.citation.rstrip(".") in saved.caption
    assert "doi:10.1080/00221686.2014.932856" in saved.caption and "not available to the project" in saved.caption
    assert "the reference paper's experiment, a measurement" in saved.caption

    fig, ax = new_figure()  # another bend: the experiment does not belong on its map
    plot_onset_map(runs, curves, [BendGeometry(D=0.3, R=0.9, Theta_deg=90.0)], ax, [])
    assert not any(c.get_label().startswith("measured") for c in ax.collections)
    plt.close(fig)


def test_an_upper_bound_where_the_flow_is_helical_already_at_the_lowest_froude_number():
    runs = onset_runs([(0.6, 1.2, "no_turning", 0.0905), (0.6, 1.6, "helical", 0.0897),  # within the 2% tolerance
                       (0.7, 1.1, "helical", 0.105), (0.7, 1.3, "helical", 0.105), (0.8, 1.1, "helical", 0.12)])
    table = boundary_table(runs)
    cells = {round(r["h0_over_D"], 3): r for r in table.rows}
    assert sorted(cells) == [0.6, 0.7, 0.8]  # no depth dropped; 0.6 is one depth although achieved ones differ
    assert cells[0.7]["fr0_onset"] == "< 1.1" and cells[0.8]["fr0_onset"] == "< 1.1"
    assert cells[0.7]["bound"].startswith("upper bound")
    assert isinstance(cells[0.6]["fr0_onset"], float) and 1.2 < cells[0.6]["fr0_onset"] < 1.7
    fig, ax = new_figure()
    plot_onset_map(runs, [], [PAPER_BEND], ax, [])
    bounds = [c for c in ax.collections if c.get_label() == BOUND_STYLE["upper"]["label"]]
    assert len(bounds) == 1
    np.testing.assert_allclose(sorted(map(tuple, bounds[0].get_offsets())), [(0.7, 1.1), (0.8, 1.1)])
    arrow = bounds[0].get_paths()[0].vertices
    assert arrow[:, 1].max() == pytest.approx(0.0, abs=1e-9) and arrow[:, 1].min() < -0.3  # from the value down
    assert ax.get_ylim()[0] < 1.1 - 0.05 * np.ptp(ax.get_ylim())  # the arrows are inside the axes
    plt.close(fig)


# --------------------------------------------------------------------------- speed vs accuracy


def _dp_study(tmp_path, attrs):
    """Four spacings of the calibration case; attrs per Δp0 [mm] (resumed_at_s, cpu_time_s, ...)."""
    rows = []
    for k, (dp, wobble, wall) in enumerate(((0.0035, 0.0, 900.0), (0.0045, 0.02, 300.0), (0.006, 0.05, 90.0),
                                            (0.007, 0.08, 50.0))):
        rows.append(_row(f"d{k}", parameters(dp=dp), 1, 22.0, 0.1, "calibration", wobble=wobble, wall=wall,
                         attrs=attrs.get(round(dp * 1000, 1), {})))
    return load_study_results(write_study(tmp_path / "dp", "dp", rows, ["numerics.dp"], parameters()))


def test_the_reference_run_is_drawn_as_the_reference_and_particle_steps_come_first(tmp_path, monkeypatch):
    clean = {"resumed_at_s": "[]", "cpu_time_s": 2 * 0.95 * 90.0, "numba_threads": 2}
    study = _dp_study(tmp_path, {3.5: {"resumed_at_s": "[]", "cpu_time_s": 1700.0, "numba_threads": 2},
                                 4.5: {"resumed_at_s": "[0.41]"}, 6.0: clean,
                                 7.0: {"resumed_at_s": "[]", "cpu_time_s": 2 * 0.4 * 50.0, "numba_threads": 2}})
    acc = study_accuracy(study)
    err = cost_accuracy.error_measure(study, acc)
    assert err.references == {"d0"} and err.reference_words == "the finest complete run"
    quality = cost_accuracy.wall_time_quality(study, study.table.index)
    assert quality["d0"] == "" and quality["d2"] == ""
    assert quality["d1"].startswith("resumed") and quality["d3"].startswith("shared its cores")
    table = cost_accuracy.cost_accuracy_table(study, "numerics.dp", err)
    by_run = {r["run_id"]: r for r in table.rows}
    assert by_run["d0"]["pareto_steps"] == "reference" and by_run["d0"]["error"] == 0.0
    assert by_run["d1"]["pareto_steps"] == "yes"  # with the reference out, the finest other run is on the front
    assert by_run["d3"]["wall_clean"].startswith("shared its cores")

    kept = _capture(monkeypatch, cost_accuracy)
    cost_accuracy.cost_accuracy_figure(study, "numerics.dp", err, tmp_path)
    (fig, caption), = kept
    steps, wall = fig.axes[:2]
    assert steps.get_xlabel().startswith("particle-steps") and wall.get_xlabel().startswith("wall time")
    for ax in (steps, wall):
        by_label = {c.get_label(): c for c in ax.collections}
        ref = [c for lab, c in by_label.items() if lab.startswith("reference run (error 0 by construction)")]
        assert len(ref) == 1 and ref[0].get_offsets()[0][1] == 0.0
        front = np.concatenate([c.get_offsets() for lab, c in by_label.items() if lab.startswith("Pareto front")])
        assert not any(np.isclose(front[:, 1], 0.0))  # the reference is not a point of the front
    hollow = {lab: c for lab, c in ((c.get_label(), c) for c in wall.collections) if "not clean (hollow)" in lab}
    assert hollow and all(c.get_facecolors().size == 0 or (c.get_facecolors()[:, 3] == 0).all()
                          for c in hollow.values())
    hollow_costs = np.concatenate([c.get_offsets()[:, 0] for c in hollow.values()])
    assert sorted(hollow_costs) == [50.0, 300.0]  # the resumed 4.5 mm run and the 7 mm run that shared its cores
    steps_hollow = [c for c in steps.collections if "hollow" in c.get_label()]
    assert steps_hollow == []  # particle-steps do not depend on the machine's load
    assert "Hollow in the wall-time panel" in caption and "resumed" in caption and "shared its cores" in caption
    assert "Diamond and dotted line: the reference, the finest complete run" in caption
    plt.close(fig)


def test_in_the_alpha_study_the_reference_is_alpha_0_at_the_same_spacing(tmp_path):
    rows = [_row(f"a{k}", parameters(alpha=alpha, dp=0.0045), 1, 22.0, 0.1, "calibration", wobble=wobble)
            for k, (alpha, wobble) in enumerate(((0.1, 0.03), (0.0, 0.0), (0.2, 0.06)))]
    study = load_study_results(write_study(tmp_path / "alpha", "alpha", rows, ["numerics.alpha"], parameters()))
    err = cost_accuracy.error_measure(study, study_accuracy(study))
    assert err.references == {"a1"} and err.reference_words == "α = 0 at the same spacing"
    assert "α = 0 at the same spacing" in err.description and "finest" not in err.description


# --------------------------------------------------------------------------- profiles


def _alpha_study(tmp_path):
    """α = 0.2, 0, 0.1, 0.01 written in that order (not sorted), all helical with crown-share evidence."""
    evidence = {"crown_share": {str(k): (0.0 if k < 5 else 0.9) for k in range(12)}, "steady": True,
                "window_samples": [0, 5], "reason": "crown wetted 90% of the time at theta = 20 deg"}
    rows = [_row(f"r{k}", parameters(alpha=alpha), 1, 22.0, 0.1, "calibration",
                 attrs={"classification_evidence": json.dumps(evidence)})
            for k, alpha in enumerate((0.2, 0.0, 0.1, 0.01))]
    return load_study_results(write_study(tmp_path / "alpha", "alpha", rows, ["numerics.alpha"], parameters()))


def test_profile_panels_follow_the_swept_parameter_their_titles_fit_and_helical_panels_show_why(tmp_path,
                                                                                               monkeypatch):
    study = _alpha_study(tmp_path)
    assert build._profile_order(study, list(study.datasets)) == ["r1", "r3", "r2", "r0"]  # α ascending
    kept = _capture(monkeypatch, profiles)
    build._profiles([study], build._Output(tmp_path / "out"), tmp_path / "studies")  # no study files there
    (fig, caption), = kept
    panels = [ax for ax in fig.axes if ax.get_title()]
    titles = [ax.get_title().replace("\u00a0", " ") for ax in panels]  # no-break spaces keep "α = 0" on a line
    assert [t.split("\n")[0] for t in titles] == ["α = 0", "α = 0.01", "α = 0.1", "α = 0.2"]
    renderer = fig.canvas.get_renderer()
    titles = [ax.title.get_window_extent(renderer) for ax in panels]
    for box in titles:  # inside the figure
        assert box.x0 >= 0 and box.x1 <= fig.bbox.width and box.y1 <= fig.bbox.height
    for a, b in zip(titles, titles[1:]):  # and apart from their neighbours in the same row
        if abs(a.y0 - b.y0) < 1:
            assert a.x1 <= b.x0
    twins = [ax for ax in fig.axes if not ax.get_title() and ax.patches]
    assert len(twins) == 4  # one crown-share axis per helical panel
    heights = sorted({round(p.get_height(), 6) for p in twins[0].patches})
    assert heights == [0.0, 90.0]  # the crown wetted 90% of the window from the sixth section on
    assert "crown was wetted" in caption
    plt.close(fig)


def test_spacing_panels_run_from_coarse_to_fine(tmp_path):
    study = _dp_study(tmp_path, {})
    assert build._profile_order(study, ["d0", "d1", "d2", "d3"]) == ["d3", "d2", "d1", "d0"]  # 7, 6, 4.5, 3.5 mm


# --------------------------------------------------------------------------- missing runs, citation


def _planned_study(tmp_path):
    """A study file with four spacings, and run files for three of them as its sweep would write."""
    scene = Path(__file__).resolve().parents[1] / "studies" / "scenes" / "calibration_helical.toml"
    spec_folder = tmp_path / "studies"
    spec_folder.mkdir()
    (spec_folder / "spacing.toml").write_text(
        f'[study]\nname = "spacing"\nscene = "{scene}"\n\n[[grid]]\nname = "dp"\n'
        'numerics.dp = [0.0035, 0.0045, 0.006, 0.007]\n', encoding="utf-8")
    spec = load_spec(spec_folder / "spacing.toml")
    rows = []
    for run in spec.runs[1:]:  # the 3.5 mm run has no run file yet
        params = to_dict(run.config)
        rows.append({"run_id": run.run_id, "case": run.label,
                     "ds": run_dataset(run.run_id, params, 1, 20.0, 0.1, wobble=1000 * run.config.numerics.dp / 100)})
    folder = write_study(tmp_path / "results" / "spacing", "spacing", rows, ["numerics.dp"], to_dict(spec.base))
    (folder / "logs").mkdir()
    (folder / "logs" / f"{spec.runs[0].run_id}.log").write_text("started\n", encoding="utf-8")
    return spec_folder, folder, spec


def test_a_study_with_missing_runs_says_so_at_the_top_of_its_sections(tmp_path, monkeypatch):
    spec_folder, folder, spec = _planned_study(tmp_path)
    study = load_study_results(folder)
    done, total, missing = build.missing_runs(study, spec_folder)
    assert (done, total) == (3, 4) and len(missing) == 1
    assert missing[0].startswith("Δp0 = 3.5 mm") and spec.runs[0].run_id in missing[0] and "log" in missing[0]
    monkeypatch.chdir(tmp_path)  # the project folder: its studies/ is spec_folder
    page = build.build_report(folder, tmp_path / "report").read_text(encoding="utf-8")
    notice = "spacing: 3 of 4 runs complete; missing: Δp0 = 3.5 mm"
    for title in ("Summary", "Sensitivity to α and Δp0", "Speed vs accuracy", "Surface profiles along the bend"):
        section = page.split(f"<h2>{title}</h2>", 1)[1].split("<h2>", 1)[0]
        assert notice in section, title
        assert section.index(notice) < section.index("<figure") if "<figure" in section else True, title
    assert "the finest complete run (Δp0 = 4.5 mm" in page  # finest means the finest complete run


def test_a_folder_that_only_shares_the_name_of_a_study_file_is_not_measured_against_it(tmp_path):
    spec_folder, _, _ = _planned_study(tmp_path)
    rows = [_row("x0", parameters(dp=0.0045), 1, 22.0, 0.1, "c"), _row("x1", parameters(dp=0.006), 1, 22.0, 0.1, "c")]
    other = load_study_results(write_study(tmp_path / "other" / "spacing", "spacing", rows, ["numerics.dp"], parameters()))
    assert build.missing_runs(other, spec_folder) is None


def test_the_report_header_cites_the_reference_paper_in_full_and_never_says_seed(tmp_path):
    spec_folder, folder, _ = _planned_study(tmp_path)
    page = build.build_report(folder, tmp_path / "report").read_text(encoding="utf-8")
    head = page.split("<nav>", 1)[0]
    for part in ("Rosić, Kolarević, Savić, Đorđević, Kapor",
                 "Numerical modelling of supercritical flow in circular conduit bends using SPH method",
                 "Journal of Hydrodynamics", "doi:10.1016/S1001-6058(16)60744-8"):
        assert part in REFERENCE_PAPER and part.replace('"', "&quot;") in head
    # the limit-curve files' own notes (sphflow/data/curves/*.toml) are quoted as they are; everything the
    # report writes itself (captions, notes, headings) says "the reference paper"
    text = re.sub(r"<h3>Limit curves</h3>.*?<h2>", "<h2>", page, flags=re.S)
    text = re.sub(r'src="data:[^"]*"', "", text)
    assert not re.search(r"\bseed\b", text, re.IGNORECASE)


def test_the_stability_baseline_is_the_studys_own_base_setting(tmp_path):
    from sphflow.report import stability

    study = _alpha_study(tmp_path)  # α = 0.2, 0, 0.1, 0.01: one run each, so no value is "most common"
    combos = stability.combinations(study.table)
    base = stability.base_setting([study.base])
    assert base["numerics.alpha"] == "0"
    labels = stability.setting_labels(combos, stability.reference_setting(combos, base))
    by_alpha = dict(zip(combos["numerics.alpha"], labels))
    assert by_alpha == {"0.2": "α = 0.2", "0": "baseline", "0.1": "α = 0.1", "0.01": "α = 0.01"}
    assert stability.base_setting([{"numerics.dp": 0.0045}, {"numerics.dp": 0.015}])["numerics.dp"] == \
        stability.BASE_DIFFERS  # two studies with their own bases: neither is the baseline of both


def test_at_one_spacing_the_reference_is_the_studys_base_setting_not_the_first_run(tmp_path):
    rows = [_row(f"c{k}", parameters(courant=courant), 1, 22.0, 0.1, f"courant={courant}", wobble=wobble)
            for k, (courant, wobble) in enumerate(((0.5, 0.03), (0.3, 0.0), (0.7, 0.06)))]
    study = load_study_results(write_study(tmp_path / "st", "st", rows, ["numerics.courant"], parameters(courant=0.3)))
    acc = study_accuracy(study)
    assert acc.reference_runs() == {"c1"} and acc.cv["c1"] == 0.0 and acc.cv["c0"] > 0
    assert "the study's base setting at the same spacing" in acc.caption() and "finest" not in acc.caption()
    assert cost_accuracy.error_measure(study, acc).reference_words == "the study's base setting"
