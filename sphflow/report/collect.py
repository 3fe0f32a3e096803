"""Read a results folder into tables: the only place the report touches netCDF files.

A study folder ``results/<study>/`` holds ``study.nc`` (one row per complete run, see
docs/run_file_schema.md) and ``runs/<run_id>.nc``. A parent folder may hold several study
folders. Everything downstream works on the :class:`StudyResults` returned here: a pandas
table with one row per run (results, costs, provenance and every parameter under its dotted
name such as ``numerics.alpha``) plus the run datasets, loaded into memory, for profiles.

The table of complete runs is the study file's, as the sweep aggregated it
(sphflow.io.studyfile.aggregate_runs). A study file names every run its study defined
(``study_runs``): a run file in runs/ that it does not name is of another version of the study
(a grid since changed) and is left out, with a note, so that two versions never share a map.
Where study.nc is missing, unreadable or stale (it does not list a complete run file of the
study in runs/, or predates the columns it holds now), the same function rebuilds it in memory
from the run files, with a note; the report never writes it.
Runs whose file is not complete are read through sphflow.io.runfile.read_summary and kept
with their status and reason, without results.

Nothing here recomputes physics; missing things are recorded as NaN with a note.
"""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from ..config import flatten
from ..io import aggregate_runs, read_run_file, read_study_file, read_summary
from ..io.runfile import COST_ATTRS, CONDUIT, PROVENANCE_ATTRS, RESULTS, RunSummary
from ..io.studyfile import STUDY_RUNS_ATTR, varying_parameters

RESULT_VARIABLES = tuple(RESULTS)
#: The study file's string column that makes it current: files written before it are rebuilt.
PARAMETERS_COLUMN = "parameters"


class ResultsError(ValueError):
    """The results folder is missing, empty or unreadable; the message names it."""


@dataclass
class StudyResults:
    """One study's results: its table of runs and what was swept.

    ``table`` has one row per run (index ``run_id``); ``swept`` lists dotted parameter names
    that vary; ``base`` is the study's base configuration (flattened); ``datasets`` maps a
    run_id to its loaded run file; ``snapshots`` are inflow-test ``.npz`` files found in the
    folder; ``notes`` say what was missing or odd while reading; ``unreadable`` lists the files
    that could not be read at all, which are in no table, figure or count (a file that cannot be
    read says nothing about its run, not even its spacing). ``kind`` is the run kind of
    its files (sphflow.io.runfile): "conduit", or "inflow_2d" for a study of the 2D inflow
    test, which only the report's inflow section reads.
    """

    name: str
    folder: Path
    table: pd.DataFrame
    swept: list[str]
    base: dict
    datasets: dict[str, xr.Dataset] = field(default_factory=dict)
    snapshots: list[Path] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    kind: str = CONDUIT
    unreadable: list[tuple[Path, str]] = field(default_factory=list)
    """Files under runs/ that cannot be read as netCDF (path, why): no row, figure or count."""


def bend_geometry_of(params: dict):
    """(D [m], R [m], Theta [degree]) of a pipe-bend run from its flattened parameters
    (``scene.diameter``, ``scene.bend_radius``, ``scene.deflection_deg``), or None."""
    values = [params.get(f"scene.{name}") for name in ("diameter", "bend_radius", "deflection_deg")]
    if all(_finite(v) for v in values):
        return tuple(float(v) for v in values)
    return None


def _finite(value) -> bool:
    try:
        return math.isfinite(float(value))
    except (TypeError, ValueError):
        return False


# --------------------------------------------------------------------------- study files


def _study_file(path: Path, summaries: list[RunSummary], notes: list[str]) -> xr.Dataset | None:
    """The study file at ``path`` when it can be read (None, with a note, when it cannot)."""
    if not path.exists():
        notes.append(f"{path.parent}: no study.nc; the run table is built from run files alone")
        return None
    try:
        ds = read_study_file(path)
        if "run" not in ds.dims:
            raise ResultsError(f"{path}: study file has no 'run' dimension")
    except Exception as err:  # noqa: BLE001 - a damaged study.nc is rebuilt from the run files
        if not summaries:
            raise ResultsError(f"{path} cannot be read ({type(err).__name__}: {err}) and runs/ holds "
                               "no readable run file; nothing to report") from None
        why = (str(err).splitlines() or [""])[0][:200]
        notes.append(f"{path} cannot be read ({type(err).__name__}: {why}); the run table is rebuilt "
                     f"from the {len(summaries)} readable run file(s) in {path.parent / 'runs'} (`sphflow sweep` of "
                     "the study writes study.nc again)")
        return None
    return ds


def _stale(ds: xr.Dataset, complete: dict[str, RunSummary]) -> str:
    """Why the study file no longer stands for the run files ('' when it does)."""
    if PARAMETERS_COLUMN not in ds.variables:
        return "predates the runs' parameters and provenance it holds now"
    listed = {str(v) for v in ds["run_id"].values} if "run_id" in ds.coords else set()
    unlisted = sorted(set(complete) - listed)
    if unlisted:
        return f"does not list {len(unlisted)} complete run file(s) in runs/ (e.g. {unlisted[0]}.nc)"
    return ""


def _study_runs(ds: xr.Dataset | None) -> set[str] | None:
    """The run_ids a study file says its study defined (None for a file that predates the list)."""
    if ds is None or STUDY_RUNS_ATTR not in ds.attrs:
        return None
    return set(str(ds.attrs[STUDY_RUNS_ATTR]).split())


def _other_versions(summaries: list[RunSummary], old: xr.Dataset | None, study_path: Path,
                    notes: list[str]) -> list[RunSummary]:
    """The run files of the study that ``old`` describes; the others are named in one note."""
    members = _study_runs(old)
    if members is None:
        return summaries
    foreign = [s for s in summaries if s.run_id not in members]
    if foreign:
        names = ", ".join(f"{s.path.name} ({s.status or 'incomplete'})" for s in foreign[:6])
        more = f" and {len(foreign) - 6} more" if len(foreign) > 6 else ""
        notes.append(f"{len(foreign)} run file(s) in {study_path.parent / 'runs'} are not runs of the study as "
                     f"{study_path.name} (written {old.attrs.get('date_created', '?')}) defines it: {names}{more}. "
                     "They are of another version of the study (or were copied in) and are left out of every "
                     "table, figure and count; `sphflow sweep` of the study that made them lists them again")
    return [s for s in summaries if s.run_id in members]


def _axes_of(ds: xr.Dataset | None) -> list[str]:
    """The swept parameters (dotted) of a study file: the coordinates its ``axes`` names."""
    if ds is None:
        return []
    names = [n for n in str(ds.attrs.get("axes", "")).split() if n in ds.coords]
    return [str(ds[n].attrs.get("parameter", n.replace("__", "."))) for n in names]


def _rebuild(folder: Path, complete: dict[str, RunSummary], old: xr.Dataset | None) -> xr.Dataset | None:
    """study.nc as the sweep makes it (sphflow.io.studyfile.aggregate_runs), from the complete
    run files, keeping what the old file knew that run files do not: the study's name, its
    axes, case labels and base configuration. A run the old file gave no label has an empty
    ``case`` (the report then names it by its flow case). None when no run file is complete."""
    if not complete:
        return None
    summaries = list(complete.values())
    parameters = [s.parameters for s in summaries]
    axes = varying_parameters(parameters, _axes_of(old))
    labels, base, name = {}, {}, folder.name
    if old is not None:
        name = str(old.attrs.get("study", name)) or name
        if "case" in old.variables and "run_id" in old.coords:
            labels = {str(r): str(c) for r, c in zip(old["run_id"].values, old["case"].values) if str(c)}
        try:
            base = json.loads(old.attrs.get("parameters_json", "{}") or "{}")
        except json.JSONDecodeError:
            base = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # every file given was read just before
        ds = aggregate_runs([s.path for s in summaries], study_name=name, axes=axes, case_labels=labels,
                            base_parameters=base, study_runs=_study_runs(old))
    cases = np.array([labels.get(str(rid), "") for rid in ds["run_id"].values], dtype=str)
    return ds.assign(case=("run", cases, ds["case"].attrs))


def _study_rows(ds: xr.Dataset) -> dict[str, dict]:
    """run_id -> row of a (current) study file: its variables and the run's flattened parameters
    (which hold the swept ones, so the axis coordinates are not repeated)."""
    columns = {str(name): ds[name].values for name in ds.data_vars if ds[name].dims == ("run",)}
    columns["run_id"] = ds["run_id"].values
    rows = {}
    for i in range(ds.sizes["run"]):
        rec = {name: _plain(values[i]) for name, values in columns.items()}
        rec.update(flatten(json.loads(rec.pop(PARAMETERS_COLUMN) or "{}")))
        rows[str(rec["run_id"])] = rec
    return rows


def _plain(value):
    value = value.item() if hasattr(value, "item") else value
    return value.decode() if isinstance(value, bytes) else value


def _summary_row(summary: RunSummary) -> dict:
    """The row of a run from its own file: what it says about itself, and its results only
    when it is complete."""
    row = {"run_id": summary.run_id, **flatten(summary.parameters), **summary.costs, **summary.provenance,
           "status": summary.status, "failure_reason": summary.failure_reason, "path": str(summary.path)}
    row.update({name: summary.results.get(name, math.nan) if summary.complete else math.nan
                for name in RESULT_VARIABLES})
    if not summary.complete:
        row["status"] = summary.status or "incomplete"
        row["failure_reason"] = summary.failure_reason or f"run file incomplete: {summary.problem}"
    return row


def load_study_results(folder: str | Path) -> StudyResults:
    """Read one study folder (``study.nc`` and ``runs/*.nc``); see the module docstring."""
    folder = Path(folder)
    notes: list[str] = []
    study_path = folder / "study.nc"
    run_paths = sorted((folder / "runs").glob("*.nc")) if (folder / "runs").is_dir() else []
    if not study_path.exists() and not run_paths:
        raise ResultsError(f"{folder}: no study.nc and no runs/*.nc; nothing to report")

    summaries, unreadable = [], []
    for path in run_paths:
        try:
            summaries.append(read_summary(path))
        except Exception as err:  # noqa: BLE001 - nothing in it can be trusted, not even its parameters: no row
            problem = f"cannot be read ({type(err).__name__}: {err})"
            unreadable.append((path, problem))
            notes.append(f"unreadable run file {path}: {problem}; it is left out of every table, figure and count")
    old = _study_file(study_path, summaries, notes)
    summaries = _other_versions(summaries, old, study_path, notes)
    complete = {s.run_id: s for s in summaries if s.complete}
    study = old
    why = _stale(old, complete) if old is not None else "missing"
    if why:
        if old is not None:
            notes.append(f"{study_path} {why}; the run table is rebuilt from the run files in {folder / 'runs'} "
                         "(`sphflow sweep` of the study writes study.nc again)")
        try:
            study = _rebuild(folder, complete, old)
        except ValueError as err:  # e.g. run files of two kinds: no study file can hold them
            notes.append(f"the run files in {folder / 'runs'} cannot be aggregated into a study file ({err}); "
                         "each run is read from its own file")
            study = None
    listed = _study_rows(study) if study is not None else {}

    rows, datasets = {}, {}
    for summary in summaries:
        rid = summary.run_id
        if summary.complete:
            rows[rid] = {**listed.pop(rid), "path": str(summary.path)} if rid in listed else _summary_row(summary)
            datasets[rid] = read_run_file(summary.path)
        else:
            listed.pop(rid, None)  # the file says more than a study file that still lists it
            problem = f"status = {summary.status!r}" if summary.status != "complete" else summary.problem
            notes.append(f"{summary.path.name}: not complete ({problem}); its results are not used")
            rows[rid] = _summary_row(summary)
    for rid, rec in listed.items():  # listed in study.nc but no readable run file
        notes.append(f"{rid}: listed in study.nc but runs/{rid}.nc is missing or unreadable; its results come "
                     "from study.nc and it has no profile")
        rows[rid] = {**rec, "path": ""}
    if old is not None and study is old:
        notes += [n for n in _skipped_notes(old.attrs) if not any(f"runs/{rid}.nc" in n for rid in rows)]

    table = pd.DataFrame(list(rows.values()))
    if table.empty:
        what = f"; {len(unreadable)} unreadable file(s) in runs/, e.g. {unreadable[0][0]}" if unreadable else ""
        raise ResultsError(f"{folder}: study.nc lists no runs and runs/ holds no readable run file{what}; "
                           "nothing to report")
    table = _typed(table.set_index("run_id", drop=False))
    records = table.to_dict("records")
    table["flow_case"] = [flow_case(r) for r in records]
    table["case"] = [c or fc for c, fc in zip(table["case"], table["flow_case"])]
    attrs = study.attrs if study is not None else {}
    name = str(attrs.get("study", "")) or folder.name
    swept = _axes_of(study) or varying_parameters([s.parameters for s in summaries])
    table["study"] = name
    try:
        base = flatten(json.loads(attrs.get("parameters_json", "{}") or "{}"))
    except json.JSONDecodeError:
        base = {}
        notes.append("study.nc: parameters_json is not valid JSON; base values taken as the most common")
    kinds = {s.run_kind for s in complete.values()} | ({str(attrs["run_kind"])} if "run_kind" in attrs else set())
    if len(kinds) > 1:
        notes.append(f"its files mix run kinds {sorted(kinds)}; read as {CONDUIT}")
    kind = kinds.pop() if len(kinds) == 1 else CONDUIT
    return StudyResults(name=name, folder=folder, table=table, swept=swept, base=base, datasets=datasets,
                        snapshots=sorted(folder.rglob("inflow_snapshot*.npz")), notes=notes, kind=kind,
                        unreadable=unreadable)


def _typed(table: pd.DataFrame) -> pd.DataFrame:
    """Every column the report reads, with one type: text '' and numbers NaN where missing."""
    for col in ("case", "status", "failure_reason", "path") + PROVENANCE_ATTRS:
        if col not in table:
            table[col] = ""
        table[col] = table[col].fillna("").astype(str)
    for col in RESULT_VARIABLES + COST_ATTRS:
        if col not in table:
            table[col] = math.nan
        table[col] = pd.to_numeric(table[col], errors="coerce")
    return table


def _skipped_notes(attrs: dict) -> list[str]:
    """The study file's ``skipped_runs`` (JSON list of {path, reason}) as report notes."""
    try:
        skipped = json.loads(attrs.get("skipped_runs", "[]") or "[]")
    except json.JSONDecodeError:
        return ["study.nc: skipped_runs is not valid JSON"]
    return [f"skipped when the study file was made: {item.get('path', '?')}: {item.get('reason', '?')}"
            for item in skipped if isinstance(item, dict)]


def flow_case(row) -> str:
    """The physical case of a run (scene, h0/D, Fr0, bend geometry), whatever the study calls it.

    Runs that differ only in numerics share a flow case; CV(RMSE) against the finest run is
    only meaningful within one.
    """
    parts = []
    name = row.get("scene.name")
    if isinstance(name, str) and name and name != "pipe_bend":
        parts.append(name)
    h, fr = row.get("scene.h0_over_D"), row.get("scene.froude")
    if _finite(h):
        parts.append(f"h0/D = {float(h):.4g}")
    if _finite(fr):
        parts.append(f"Fr0 = {float(fr):.4g}")
    geom = bend_geometry_of(row)
    if geom:
        parts.append(f"D = {geom[0]:g} m, R/D = {geom[1] / geom[0]:.3g}, Θ = {geom[2]:g}°")
    return ", ".join(parts) or "unnamed case"


def is_study_folder(folder: Path) -> bool:
    return (folder / "study.nc").exists() or (folder / "runs").is_dir()


def find_study_folders(results_dir: str | Path) -> list[Path]:
    """The study folder itself, or the study folders directly inside a parent folder."""
    results_dir = Path(results_dir)
    if not results_dir.is_dir():
        raise ResultsError(f"{results_dir}: results folder does not exist")
    if is_study_folder(results_dir):
        return [results_dir]
    found = sorted(p for p in results_dir.iterdir() if p.is_dir() and is_study_folder(p))
    if not found:
        raise ResultsError(f"{results_dir}: holds no study (no study.nc or runs/ in it or in its sub-folders)")
    return found


def load_results(results_dir: str | Path) -> list[StudyResults]:
    """Every study under ``results_dir`` (a study folder or a parent of several)."""
    return [load_study_results(folder) for folder in find_study_folders(results_dir)]


def all_runs(studies: list[StudyResults]) -> pd.DataFrame:
    """All studies' run tables stacked (index reset; ``study`` column says where a row is from)."""
    return pd.concat([s.table.reset_index(drop=True) for s in studies], ignore_index=True, sort=False)


def is_complete(table: pd.DataFrame) -> pd.Series:
    return table["status"] == "complete"


__all__ = ["ResultsError", "StudyResults", "bend_geometry_of", "load_study_results", "find_study_folders",
           "load_results", "all_runs", "is_complete", "flow_case"]
