"""Build the whole report from a results folder: figures, tables and report.html.

``build_report(results_dir)`` reads netCDF files only (via :mod:`collect`) and never runs
or re-diagnoses a simulation, so a report can be rebuilt anywhere the results are copied.
``results_dir`` is one study folder (``study.nc`` + ``runs/``) or a parent of several; the
output goes to ``<results_dir>/report/`` unless ``out_dir`` is given::

    report/
      report.html          self-contained page (figures embedded)
      figures/*.png|svg    every figure in both formats
      tables/*.csv|md|tex  every table in three formats
"""

from __future__ import annotations

import json
import math
import warnings
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pandas as pd

from .. import __version__
from ..diagnostics.classify import FLOW_CLASSES, HELICAL, NO_RESULT, class_name
from ..io.inflow_runfile import snapshots_of
from ..io.runfile import CONDUIT, INFLOW_2D
from ..data import curve_folder
from ..project import studies_folder
from .limit_curves import BendGeometry, CurveFileError, load_curve
from . import accuracy, cost_accuracy, inflow, onset_map, profiles, provenance, sensitivity, stability, wave_angle
from .collect import StudyResults, all_runs, bend_geometry_of, load_results
from .figures import MEASURED_BETA_DEG, REFERENCE_PAPER, is_calibration_case, slug
from .html import FigureBlock, Heading, Paragraph, Section, TableBlock, render_html
from .tables import MISSING, Table, write_table

PROFILES_PER_FIGURE = 12


class _Output:
    """Where figures and tables go; writes each table in its three formats on the way."""

    def __init__(self, out_dir: Path):
        self.root = out_dir
        self.figures = out_dir / "figures"
        self.tables = out_dir / "tables"

    def table(self, table: Table) -> TableBlock:
        return TableBlock(table, write_table(table, self.tables))


def _num(value, spec: str = "g", missing: str = MISSING) -> str:
    try:
        v = float(value)
    except (TypeError, ValueError):
        return missing
    return format(v, spec) if math.isfinite(v) else missing


def _prepare(studies: list[StudyResults]) -> pd.DataFrame:
    """All runs with the onset-map columns h0_over_D, fr0 and flow_class_name added."""
    runs = all_runs(studies)
    runs["h0_over_D"] = _column(runs, "scene.h0_over_D")
    runs["fr0"] = _column(runs, "scene.froude")
    runs["flow_class_name"] = [class_name(v) if s == "complete" else NO_RESULT
                               for v, s in zip(runs["flow_class"], runs["status"])]
    return onset_map.achieved_inflow(runs)


def _number(value) -> float:
    """A row's value as a float; NaN when missing or not a number."""
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _column(runs: pd.DataFrame, name: str) -> pd.Series:
    """A parameter column as floats (NaN for runs whose scene has no such parameter)."""
    if name not in runs:
        return pd.Series(math.nan, index=runs.index, dtype=float)
    return pd.to_numeric(runs[name], errors="coerce").astype(float)


def _geometries(rows: pd.DataFrame) -> list[BendGeometry]:
    found = set()
    for rec in rows.to_dict("records"):
        geom = bend_geometry_of(rec)
        if geom:
            found.add(tuple(round(v, 9) for v in geom))
    return [BendGeometry(*g) for g in sorted(found)]


def missing_runs(study: StudyResults, study_folder: Path) -> tuple[int, int, list[str]] | None:
    """(complete, planned, what is missing) for a study whose file lists its runs, else None.

    The study's file is ``<study_folder>/<name>.toml`` (the project's ``studies``, sphflow.project)
    when it names the same study and at least one complete run of the study is one of its runs
    (same run_id), so that an unrelated folder of that name is never measured against it; an
    onset search, whose runs its search decides, lists none. A planned run counts as complete
    when a complete run of the study has its run_id or its swept values (run_ids change with
    the code's defaults; the values do not). Runs listed in
    study.nc without a run file count as planned too. A missing run whose log is in
    ``logs/`` is said to be under way or stopped.
    """
    complete = study.table[study.table["status"] == "complete"]
    planned: list[tuple[str, str]] = []  # (run_id, what)
    path = study_folder / f"{study.name}.toml"
    spec = None
    if path.is_file():
        try:
            from ..study.spec import load_study as load_spec

            spec = load_spec(path)
        except Exception:  # noqa: BLE001 - a study file that no longer reads says nothing about these runs
            spec = None
    if spec is not None and not (spec.name == study.name and spec.runs
                                 and set(complete["run_id"]) & {run.run_id for run in spec.runs}):
        spec = None  # not the file these runs came from (none of them is one of its runs), or no runs listed
    if spec is not None:
        for run in spec.runs:
            hit = complete["run_id"] == run.run_id
            if run.params:
                same = pd.Series(True, index=complete.index)
                for key, value in run.params.items():
                    same &= sensitivity.same_value(complete[key], value) if key in complete else False
                hit |= same
            if not hit.any():
                what = ", ".join(sensitivity.parameter_text(k, v) for k, v in run.params.items()) or run.label
                planned.append((run.run_id, what))
        total = len(spec.runs)
    else:
        listed = study.table[study.table["status"] == "missing"]
        if listed.empty:
            return None
        for rid, row in listed.iterrows():
            planned.append((rid, ", ".join(sensitivity.parameter_text(k, row[k]) for k in study.swept if k in row)
                            or rid))
        total = len(study.table)
    texts = []
    for rid, what in planned:
        log = study.folder / "logs" / f"{rid}.log"
        texts.append(f"{what} (run {rid}: its log is in logs/, the run is under way or was stopped)"
                     if log.is_file() else what)
    return total - len(planned), total, texts


def _progress_notice(study: StudyResults, study_folder: Path, repeat: bool = True) -> Paragraph | None:
    """'3 of 4 runs complete; missing: Δp0 = 3.5 mm ...' for a study with missing runs, at the top
    of each section it appears in. The Summary's is the warning (class "warn"); the repeats are
    drawn the same way (class "warn repeat") but are not warnings again."""
    found = missing_runs(study, study_folder)
    if not found or not found[2]:
        return None
    done, total, missing = found
    return Paragraph(f"{study.name}: {done} of {total} runs complete; missing: {'; '.join(missing)}. What follows "
                     "is from the complete runs only.", "warn repeat" if repeat else "warn")


# --------------------------------------------------------------------------- sections


def _summary(studies: list[StudyResults], runs: pd.DataFrame | None, tests: list[StudyResults], study_folder: Path) -> Section:
    sec = Section("Summary")
    for s in tests:
        complete = int((s.table["status"] == "complete").sum())
        bad = f" ({len(s.unreadable)} unreadable file(s) in runs/ not counted)" if s.unreadable else ""
        sec.blocks.append(Paragraph(f"Study {s.name} ({s.folder}): the 2D inflow test, {len(s.table)} runs{bad}, "
                                    f"{complete} complete; swept: {', '.join(s.swept) or 'nothing'}; shown under "
                                    "2D inflow test."))
        for note in s.notes:
            sec.blocks.append(Paragraph(f"{s.name}: {note}", "warn"))
    if not studies:
        sec.blocks.append(Paragraph("No pipe-bend study in the results: no onset map, sensitivity tables, "
                                    "stability map or profiles."))
        return sec
    for s in studies:
        t = s.table
        complete = int((t["status"] == "complete").sum())
        classes = t.loc[t["status"] == "complete", "flow_class"].map(class_name).value_counts()
        cls_text = ", ".join(f"{n} {name}" for name, n in classes.items()) or "no complete run"
        swept = ", ".join(s.swept) or "nothing (a single setting)"
        bad = (f"; {len(s.unreadable)} unreadable file(s) in runs/ are not counted (see below)"
               if s.unreadable else "")
        sec.blocks.append(Paragraph(f"Study {s.name} ({s.folder}): {len(t)} runs, {complete} complete "
                                    f"({cls_text}); swept: {swept}{bad}."))
        notice = _progress_notice(s, study_folder, repeat=False)
        if notice is not None:
            sec.blocks.append(notice)
        for note in s.notes:
            sec.blocks.append(Paragraph(f"{s.name}: {note}", "warn"))
    sec.blocks.append(Paragraph("Flow classes: no turning (the outer-wall wave stays below the crown), helical "
                                "(the wave reaches the crown and the flow rolls over), choking (the section "
                                "fills), unstable (the run finished but the stability detectors flagged it)."))
    return sec


def _load_curves(folder: Path) -> tuple[list, list[str]]:
    if not folder.is_dir():
        return [], [f"Limit-curve folder {folder} does not exist: no limit curves are drawn."]
    curves, problems = [], []
    for path in sorted(folder.glob("*.toml")):
        try:
            curves.append(load_curve(path))
        except CurveFileError as err:
            problems.append(f"Limit curve not loaded: {err}")
    return curves, problems


def _onset(studies: list[StudyResults], runs: pd.DataFrame, curves, curve_problems, out: _Output) -> Section:
    sec = Section("Helical-onset map")
    onset_studies = [s.name for s in studies if {"scene.h0_over_D", "scene.froude"} & set(s.swept)]
    rows = runs[runs["study"].isin(onset_studies)] if onset_studies else runs
    rows = rows[np.isfinite(rows["h0_over_D"]) & np.isfinite(rows["fr0"])]
    which = (f"runs of the studies sweeping h0/D or Fr0 ({', '.join(onset_studies)})" if onset_studies
             else "all runs (no study sweeps h0/D or Fr0)")
    for p in curve_problems:
        sec.blocks.append(Paragraph(p, "warn"))
    if rows.empty:
        sec.blocks.append(Paragraph("No run states h0/D and Fr0 (scene.h0_over_D, scene.froude): no onset map."))
        return sec
    numerics = sorted({f"α = {_num(a)}, Δp0 = {_num(1000 * float(d))} mm"
                       for a, d in zip(rows.get("numerics.alpha", [math.nan] * len(rows)),
                                       rows.get("numerics.dp", [math.nan] * len(rows)))
                       if _num(a) != MISSING and _num(d) != MISSING}) or ["not recorded"]
    caption = (f"Flow type over (h0/D, Fr0), as the reference paper's Fig. 14, for {which}; numerics: "
               f"{'; '.join(numerics)}. Each run is drawn at the h0/D and Fr0 its gauge measured (the asked ones "
               "where it measured none). SPH onset boundary: for each h0/D asked for, the midpoint between the "
               "highest no-turning Fr0 and the lowest helical Fr0, drawn where both exist.")
    geometries = _geometries(rows)
    saved, notes, table = onset_map.onset_map_figure(rows, curves, geometries, out.figures, caption)
    sec.blocks.append(FigureBlock(saved))
    for note in notes:
        sec.blocks.append(Paragraph(note, "note"))
    sec.blocks.append(out.table(table))
    sec.blocks.append(Heading("Limit curves"))
    for c in curves:
        state = "drawn" if c.has_data else "not drawn: its coefficients are not available to the project"
        doi = f", doi:{c.doi}" if c.doi else ""
        sec.blocks.append(Paragraph(f"{c.name} [{c.kind}, {c.path.name}] — {state}. {c.citation}{doi} "
                                    f"Notes: {c.notes}"))
    return sec


def _sensitivity(studies: list[StudyResults], accs: dict, out: _Output, study_folder: Path) -> Section:
    sec = Section("Sensitivity to α and Δp0")
    sec.blocks.append(Paragraph("As the reference paper's Tables 1-2 and Figs 9-12: one parameter varied, the others "
                                "at the study's base value. The reference profile of CV(RMSE) is named in each "
                                "caption: the measurement when the run files say so, otherwise the finest complete "
                                "run where the runs differ in spacing, or α = 0 at the same spacing where only α "
                                "varies."))
    any_axis = False
    for s in studies:
        for axis in sensitivity.sensitivity_axes(s):
            any_axis = True
            sec.blocks.append(Heading(f"{s.name}: {sensitivity.AXES[axis]['symbol']}"))
            notice = _progress_notice(s, study_folder)
            if notice is not None:
                sec.blocks.append(notice)
            sec.blocks.append(out.table(sensitivity.sensitivity_table(s, axis, accs[s.name])))
            for quantity in ("beta", "xi"):
                sec.blocks.append(FigureBlock(sensitivity.sensitivity_figure(s, axis, quantity, out.figures)))
    if not any_axis:
        sec.blocks.append(Paragraph("No study sweeps numerics.alpha or numerics.dp: no sensitivity tables."))
    return sec


def _cost(studies: list[StudyResults], accs: dict, out: _Output, study_folder: Path) -> Section:
    sec = Section("Speed vs accuracy")
    drawn = False
    for s in studies:
        axes = cost_accuracy.numerics_axes(s)
        if not axes:
            continue
        err = cost_accuracy.error_measure(s, accs[s.name])
        if err is None:
            sec.blocks.append(Paragraph(f"{s.name}: no error measure (no CV(RMSE) and not the calibration case "
                                        "with a measured β), so no speed-vs-accuracy chart.", "warn"))
            continue
        notice = _progress_notice(s, study_folder)
        if notice is not None:
            sec.blocks.append(notice)
        for axis in axes:
            drawn = True
            sec.blocks.append(FigureBlock(cost_accuracy.cost_accuracy_figure(s, axis, err, out.figures)))
            sec.blocks.append(out.table(cost_accuracy.cost_accuracy_table(s, axis, err)))
    if not drawn and not sec.blocks:
        sec.blocks.append(Paragraph("No study sweeps a resolution or numerics parameter: no chart."))
    return sec


def _stability(runs: pd.DataFrame, out: _Output, studies: list[StudyResults] | None = None) -> Section:
    sec = Section("Stability map")
    base = stability.base_setting([s.base for s in studies or [] if s.base])  # the studies' own base setting
    sec.blocks.append(FigureBlock(stability.stability_figure(runs, out.figures, base)))
    sec.blocks.append(out.table(stability.stability_table(runs)))
    return sec


def _profile_order(study: StudyResults, rids: list[str]) -> list[str]:
    """Run ids ordered by the swept parameters, in the study's order of them: ascending, except
    Δp0 descending (coarse to fine, as the reference paper's Fig. 8); then by run id."""
    def key(rid):
        row = study.table.loc[rid]
        out = []
        for p in study.swept:
            try:
                v = float(row.get(p))
            except (TypeError, ValueError):
                out.append((1, 0.0, str(row.get(p))))
                continue
            out.append((0 if math.isfinite(v) else 1, -v if p == "numerics.dp" else v, ""))
        return out, rid
    return sorted(rids, key=key)


def _panel_title(study: StudyResults, row: dict, fixed: set[str]) -> str:
    """What tells the panel apart (its swept values, or its case), the achieved inflow where the
    run missed the asked one by more than the gauge tolerance, then its class and run id."""
    varying = [p for p in study.swept if p not in fixed]
    parts = [sensitivity.parameter_text(p, row.get(p)) for p in varying if _num(row.get(p)) != MISSING]
    if not parts and row.get("case"):
        parts = [str(row.get("case"))]
    first = ", ".join(parts)
    achieved = _missed_gauge(row)
    return first + (f"\n{achieved}" if achieved else "") + f"\n{class_name(row.get('flow_class'))} · " \
        f"{row.get('run_id')}"


def _missed_gauge(row: dict) -> str:
    """'gauge: h0/D = 0.51, Fr0 = 2.27' for a run whose gauge depth missed h0 by more than the
    gauge tolerance ('' otherwise, or when the run measured none)."""
    frame = onset_map.achieved_inflow(pd.DataFrame([{**row, "flow_class_name": class_name(row.get("flow_class")),
                                                      "h0_over_D": _number(row.get("scene.h0_over_D")),
                                                      "fr0": _number(row.get("scene.froude"))}]))
    rec = frame.iloc[0]
    if not bool(rec["gauge_known"]) or bool(rec["gauge_met"]):
        return ""
    return f"gauge missed: h0/D = {rec['h0_over_D']:.2f}, Fr0 = {rec['fr0']:.2f}"


def _shared_text(study: StudyResults, rids: list[str]) -> tuple[str, set[str]]:
    """The parameters all panels of a figure share (numerics, the flow case), for its title."""
    rows = study.table.loc[rids]
    fixed, parts = set(), []
    for p in study.swept:
        if p in rows and rows[p].nunique(dropna=False) == 1:
            fixed.add(p)
            parts.append(sensitivity.parameter_text(p, rows[p].iloc[0]))
    for p in ("numerics.alpha", "numerics.dp"):
        if p not in study.swept and p in rows and rows[p].nunique() == 1:
            parts.append(sensitivity.parameter_text(p, rows[p].iloc[0]))
    cases = set(rows["flow_case"])
    if len(cases) == 1:
        parts.append(next(iter(cases)))
    return ", ".join(parts), fixed


def _crown_share(ds) -> tuple[np.ndarray, np.ndarray, str] | None:
    """(θ [°], share, what) on the bend sections from the run's classification evidence: the share
    of the averaging window in which the outer wall reached the crown (``crown_reach_share``, what
    today's rule decides helical by), or for older files the crown was wetted (``crown_share``,
    the rule they were classified by); None when the evidence holds neither."""
    try:
        evidence = json.loads(ds.attrs.get("classification_evidence", "{}") or "{}")
    except json.JSONDecodeError:
        return None
    what = "outer wall at the crown" if isinstance(evidence.get("crown_reach_share"), dict) else "crown wetted"
    shares = evidence.get("crown_reach_share") if what != "crown wetted" else evidence.get("crown_share")
    if not isinstance(shares, dict) or "theta" not in ds:
        return None
    theta = np.asarray(ds["theta"].values, dtype=float)
    kinds = np.asarray(ds["section_kind"].values).astype(str) if "section_kind" in ds.variables else \
        np.where(np.isfinite(theta), "bend", "other")
    keep = [k for k in range(len(theta)) if kinds[k] == "bend" and np.isfinite(theta[k]) and str(k) in shares]
    if not keep:
        return None
    return theta[keep], np.array([float(shares[str(k)]) for k in keep]), what


def _helical_reason(ds) -> str:
    """The classification's own reason for a run's class ('' when the evidence gives none)."""
    try:
        return str(json.loads(ds.attrs.get("classification_evidence", "{}") or "{}").get("reason", ""))
    except (json.JSONDecodeError, AttributeError):
        return ""


def _profiles(studies: list[StudyResults], out: _Output, study_folder: Path) -> Section:
    sec = Section("Surface profiles along the bend")
    sec.blocks.append(Paragraph("As the reference paper's Fig. 8: steady-window mean surface elevation above the "
                                "invert at the inner and outer wall of each bend section vs θ; the measured "
                                "inner-wall profile is drawn as a line where a run file names one (attribute "
                                "reference_profile). Panels are ordered by the swept parameter (α ascending, Δp0 "
                                "from coarse to fine)."))
    for s in studies:
        notice = _progress_notice(s, study_folder)
        if notice is not None:
            sec.blocks.append(notice)
        without, drawable = [], []
        for rid, ds in s.datasets.items():
            if not np.isfinite(profiles.bend_profile(ds, "inner")[1]).any() and \
                    not np.isfinite(profiles.bend_profile(ds, "outer")[1]).any():
                without.append(rid)  # no bend sections, or never steady: nothing to draw
            else:
                drawable.append(rid)
        if without:
            sec.blocks.append(Paragraph(f"{s.name}: no steady mean profile on the bend (no bend sections, or no "
                                        f"steady window found) for {len(without)} run(s): {', '.join(without)}.",
                                        "note"))
        if not drawable:
            if not s.datasets:
                sec.blocks.append(Paragraph(f"{s.name}: no complete run file, no profiles."))
            continue
        order = _profile_order(s, drawable)
        angles = wave_angle.study_angles(s)
        recomputed = False
        reasons = []
        for k in range(0, len(order), PROFILES_PER_FIGURE):
            chunk_ids = order[k:k + PROFILES_PER_FIGURE]
            shared, fixed = _shared_text(s, chunk_ids)
            items = []
            for rid in chunk_ids:
                ds, row = s.datasets[rid], s.table.loc[rid].to_dict()
                item = {"ds": ds, "title": _panel_title(s, row, fixed), "beta": float(angles.at[rid, "beta_invert"]),
                        "beta_crown": float(angles.at[rid, "beta_crown"])}
                recomputed |= bool(angles.at[rid, "crown_recomputed"])
                if class_name(row.get("flow_class")) == FLOW_CLASSES[HELICAL]:
                    item["crown_share"] = _crown_share(ds)
                    why = _helical_reason(ds)
                    if why:
                        reasons.append(f"{item['title'].split(chr(10))[0] or rid}: {why.replace('theta', 'θ')}")
                geom = bend_geometry_of(row)
                if geom:
                    item["D"] = geom[0]
                ref_path = profiles.reference_profile_path(ds, row["path"], s.folder)
                if ref_path is not None:
                    ref = profiles.read_reference_profile(ref_path)
                    if isinstance(ref, str):
                        sec.blocks.append(Paragraph(f"{s.name}/{rid}: {ref}", "warn"))
                    else:
                        item["reference"] = ref
                items.append(item)
            part = f"_{k // PROFILES_PER_FIGURE + 1}" if len(order) > PROFILES_PER_FIGURE else ""
            caption = (f"{s.name}: inner (circles) and outer (triangles) wall surface elevation along the bend"
                       f"{' (part ' + part[1:] + ')' if part else ''}, ordered by the swept parameter; dashed: pipe "
                       "crown z = D; dotted: β_invert (the wave that crossed the crown reaches the invert, the "
                       "reference paper's β); dash-dotted: β_crown (the outer-wall wave reaches the crown). Helical "
                       "panels show why they are helical: grey bars (right axis, dotted: the rule's 50%) give the "
                       "share of the steady window in which each section's outer wall reached the crown (files "
                       "classified before that rule: in which its crown was wetted).")
            if reasons:
                caption += " Why helical, in the classification's words: " + "; ".join(reasons) + "."
            if recomputed:
                caption += (" Where a run file predates β_crown, β_crown is recomputed with today's rule from its "
                            "stored elevations (its β_invert cannot be: the file holds no dry-arc series).")
            stem = f"{slug(s.name)}_profiles{part}"
            title = f"{s.name}: {shared}" if shared else s.name
            sec.blocks.append(FigureBlock(profiles.profile_figure(items, out.figures, stem, caption, title)))
    return sec


#: Calibration-case runs per study whose cross-sections the report draws.
CROSS_SECTIONS_PER_STUDY = 4


def _wave_angle(studies: list[StudyResults], out: _Output) -> Section:
    sec = Section("Wave angle β: definition and evidence")
    sec.blocks.append(Paragraph(
        "The reference paper calibrates on the section where the positive standing wave reaches the pipe invert "
        f"(its Fig. 7): β = {MEASURED_BETA_DEG:g}° from the bend start in the experiment (h0/D = 0.6, Fr0 = 2.28). "
        "β_invert is that section in a run: the first at or after β_crown (the wave reaches the crown) whose wall is "
        "wetted all round. The first table shows how both angles move with their rule's thresholds; the second gives "
        "the wall's largest dry arc along the bend in millimetres, so that runs at several spacings compare directly; "
        "the pictures show the particles at the gauge and at both sections."))
    drawn = False
    for s in studies:
        runs = []
        for rid in _profile_order(s, list(s.datasets)):  # in the order of the swept parameter, as the profiles
            ds, row = s.datasets[rid], s.table.loc[rid]
            D, dp = float(row.get("scene.diameter", math.nan)), float(row.get("numerics.dp", math.nan))
            if "theta" in ds and math.isfinite(D) and math.isfinite(dp):
                runs.append((rid, _panel_title(s, row.to_dict(), set()).split("\n")[0] or rid, ds, D, dp))
        if not runs:
            continue
        table = wave_angle.threshold_table(slug(s.name), runs)
        if table.rows:
            drawn = True
            sec.blocks.append(Heading(s.name))
            sec.blocks.append(out.table(table))
            arcs = wave_angle.dry_arc_table(slug(s.name), runs)
            if arcs.rows:  # rows only come from runs that recorded the arc
                sec.blocks.append(out.table(arcs))
        calibration = [r for r in runs if is_calibration_case(s.table.loc[r[0]].get("scene.h0_over_D"),
                                                              s.table.loc[r[0]].get("scene.froude"))]
        for rid, label, ds, D, dp in calibration[:CROSS_SECTIONS_PER_STUDY]:
            saved = wave_angle.cross_section_figure(ds, D, dp, out.figures, f"{slug(s.name)}_{rid}_sections",
                                                    f"{s.name}: {label} ({rid})")
            if saved is not None:
                sec.blocks.append(FigureBlock(saved))
    if not drawn:
        sec.blocks.append(Paragraph("No run has a steady window with bend sections: no wave angle to show."))
    return sec


def _snapshot_groups(results_dir: Path, studies: list[StudyResults], out_root: Path) -> list[tuple[str, list[Path]]]:
    """Inflow snapshots per study, then per folder outside any study (e.g. ``check/inflow_2d``
    written by ``sphflow check inflow_2d``), skipping the report's own output folder."""
    groups = [(s.name, s.snapshots) for s in studies if s.snapshots]
    inside = {p.resolve() for _, paths in groups for p in paths}
    loose: dict[Path, list[Path]] = {}
    for p in sorted(results_dir.rglob("inflow_snapshot*.npz")):
        if p.resolve() in inside or out_root.resolve() in p.resolve().parents:
            continue
        loose.setdefault(p.parent, []).append(p)
    for folder, paths in loose.items():
        name = folder.relative_to(results_dir).as_posix() if folder != results_dir else results_dir.name
        groups.append((name, paths))
    return groups


def _inflow(results_dir: Path, studies: list[StudyResults], tests: list[StudyResults], out: _Output) -> Section:
    sec = Section("2D inflow test")
    for s in tests:
        snaps = [{**snap, "path": s.folder / "runs" / f"{rid}.nc"}
                 for rid, ds in s.datasets.items() for snap in snapshots_of(ds)]
        caption = (f"{s.name}: particles near the buffer zone (x <= {inflow.INFLOW_WINDOW_M:g} m; inflow section "
                   "at x = 0), coloured by kind (fluid, wall, buffer), one column per buffer-zone offset δz, as "
                   "the reference paper's Fig. 5: when the front is half-way down the channel (top) and at the end "
                   "of the run.")
        saved, problems = inflow.inflow_figure(snaps, out.figures, f"{slug(s.name)}_inflow", caption)
        sec.blocks.append(FigureBlock(saved))
        sec.blocks.append(out.table(inflow.inflow_study_table(s)))
        for p in problems + s.notes:
            sec.blocks.append(Paragraph(f"{s.name}: {p}", "warn"))
    groups = _snapshot_groups(results_dir, studies + tests, out.root)
    for name, paths in groups:
        caption = (f"{name}: particles near the buffer zone (x <= {inflow.INFLOW_WINDOW_M:g} m) coloured by kind "
                   "(fluid, wall, buffer) for each buffer-zone offset δz (columns) and time (rows), as the reference "
                   "paper's Fig. 5.")
        saved, problems = inflow.inflow_figure(paths, out.figures, f"{slug(name)}_inflow", caption)
        sec.blocks.append(FigureBlock(saved))
        for p in problems:
            sec.blocks.append(Paragraph(p, "warn"))
    if not groups and not tests:
        sec.blocks.append(Paragraph("No 2D inflow study and no inflow_snapshot*.npz file in the results: the 2D "
                                    "inflow test (the reference paper's Fig. 5) is not shown."))
    return sec


def _provenance(runs: pd.DataFrame, out: _Output) -> Section:
    sec = Section("Provenance")
    sec.blocks.append(Paragraph(f"Built by sphflow {__version__} on "
                                f"{datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')} from netCDF files "
                                "alone; no simulation was run to make this report."))
    for line in provenance.versions_summary(runs):
        sec.blocks.append(Paragraph(line, "note"))
    total = runs["wall_time_s"].sum(min_count=1)
    sec.blocks.append(Paragraph(f"Total wall time of the runs: {_num(total, '.1f')} s."))
    sec.blocks.append(out.table(provenance.provenance_table(runs)))
    sec.blocks.append(out.table(provenance.versions_table(runs)))
    return sec


class ReportWarning(UserWarning):
    """A warning the report page shows (an unreadable file, a rebuilt study.nc, a limit curve
    not drawn, ...), issued through :mod:`warnings` too so that ``sphflow report`` prints it."""


def build_report(results_dir: str | Path, out_dir: str | Path | None = None,
                 curves_dir: str | Path | None = None, root: str | Path | None = None) -> Path:
    """Regenerate every figure, table and report.html from ``results_dir``; returns the page's path.

    ``curves_dir`` defaults to the limit curves shipped with the package (sphflow/data/curves).
    The studies' own files, which name the runs still missing, are read from ``<root>/studies``
    of the project folder ``root`` (default: the current folder; sphflow.project). Every warning the page shows is also issued as a :class:`ReportWarning`. Raises
    :class:`~sphflow.report.collect.ResultsError` naming the folder when there is nothing to read.
    """
    results_dir = Path(results_dir)
    everything = load_results(results_dir)
    studies = [s for s in everything if s.kind == CONDUIT]
    tests = [s for s in everything if s.kind == INFLOW_2D]
    out = _Output(Path(out_dir) if out_dir is not None else results_dir / "report")
    study_folder = studies_folder(root)
    out.root.mkdir(parents=True, exist_ok=True)
    if studies:
        runs = _prepare(studies)
        accs = {s.name: accuracy.study_accuracy(s) for s in studies}
        curves, curve_problems = _load_curves(Path(curves_dir) if curves_dir else curve_folder())
        sections = [
            _summary(studies, runs, tests, study_folder),
            _onset(studies, runs, curves, curve_problems, out),
            _sensitivity(studies, accs, out, study_folder),
            _wave_angle(studies, out),
            _cost(studies, accs, out, study_folder),
            _stability(runs, out, studies),
            _profiles(studies, out, study_folder),
        ]
    else:
        sections = [_summary([], None, tests, study_folder)]
    sections += [_inflow(results_dir, studies, tests, out), _provenance(all_runs(everything), out)]
    for sec in sections:
        for block in sec.blocks:
            if isinstance(block, Paragraph) and block.cls == "warn":
                warnings.warn(block.text, ReportWarning, stacklevel=2)
    title = "sphflow report: " + ", ".join(s.name for s in everything)
    intro = [Paragraph(f"Results folder: {results_dir}. Supercritical flow in a circular pipe bend, SPH."),
             Paragraph(f"Reference paper: {REFERENCE_PAPER}. Figures and tables name the paper's Figs 5, 8-14 and "
                       "Tables 1-2 they correspond to."),
             Paragraph(f"Missing values are shown as {MISSING}; each table's notes say why.", "note")]
    return render_html(title, intro, sections, out.root / "report.html")


__all__ = ["build_report", "ReportWarning"]
