"""The study file: one row per run, with the swept parameters as coordinates.

Reports need the results of a whole study side by side (an onset map over h0/D and Fr0, a
sensitivity table over alpha and dp). :func:`aggregate_runs` gathers the scalar results of
the run files into one table along dimension ``run``; :func:`unstack_onto` turns that table
into a grid. The run files stay the source of truth: the study file can always be rebuilt
from them, so a run file that is incomplete or damaged is skipped with a warning rather than
stopping the aggregation.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from collections import defaultdict
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np
import xarray as xr

from sphflow import __version__ as _SPHFLOW_VERSION
from sphflow.config import flatten
from sphflow.io.inflow_runfile import INFLOW_RESULTS
from sphflow.io.runfile import (
    CONDUIT,
    CONVENTIONS,
    FLOAT_RESULTS,
    INFLOW_2D,
    PROVENANCE_ATTRS,
    RESULTS,
    RunSummary,
    _utc_now,
    flow_class_attrs,
    read_netcdf_loaded,
    read_summary,
    write_netcdf_atomic,
)

#: Scalar results gathered per run kind (sphflow.io.runfile.REQUIRED_BY_KIND).
RESULTS_BY_KIND = {CONDUIT: RESULTS, INFLOW_2D: INFLOW_RESULTS}

#: Run attributes copied into the study file, with (units, long_name); the integer ones are int64.
RUN_COSTS: dict[str, tuple[str, str]] = {
    "wall_time_s": ("s", "wall-clock time of the run"),
    "steps": ("1", "time steps of the run"),
    "particles": ("1", "number of particles of the run"),
    "particle_steps": ("1", "particles x time steps of the run"),
    "particle_steps_per_second": ("s-1", "particle_steps / wall_time_s"),
    "simulated_time_s": ("s", "simulated time the run reached"),
}
INT_COSTS = ("steps", "particles", "particle_steps")
#: Attribute listing every run the study defined when its file was written (space separated),
#: complete or not: a run file in runs/ that it does not name belongs to another version of the
#: study (sphflow.report.collect leaves it out).
STUDY_RUNS_ATTR = "study_runs"
#: String variables per run, with their long_name: the run's labels, its whole configuration
#: (so that a reader needs no run file for a parameter) and its provenance.
RUN_LABELS: dict[str, str] = {
    "status": "status of the run file",
    "failure_reason": "why the run failed or was classified unstable (empty when none)",
    "case": "label of the run in figures and tables",
    "parameters": "the run's resolved configuration as JSON (its run file's parameters attribute)",
    **{name: f"the run file's {name} attribute (empty when it has none)" for name in PROVENANCE_ATTRS},
}


def axis_name(dotted: str) -> str:
    """Coordinate name of a swept parameter: "scene.h0_over_D" -> "scene__h0_over_D"."""
    return dotted.replace(".", "__")


# --------------------------------------------------------------------------- aggregation


def aggregate_runs(run_paths: Iterable[str | os.PathLike], *, study_name: str, axes: list[str],
                   case_labels: Mapping[str, str] | None = None,
                   base_parameters: Mapping[str, Any] | None = None,
                   study_runs: Iterable[str] | None = None) -> xr.Dataset:
    """One row per complete run along ``run``; coordinates ``run_id`` and one per axis.

    ``axes`` are dotted paths into each run's ``parameters`` ("scene.h0_over_D").
    ``case_labels`` maps run_id -> label (default: "axis=value, ..."). ``study_runs``, when
    given, is every run_id the study defines (complete or not), stored as the attribute
    ``study_runs``. Runs whose file is
    missing, incomplete, corrupt or lacks an axis are skipped with one ``UserWarning``
    listing them; a run_id seen twice is kept once. An axis that no readable run has raises
    ``ValueError`` (a misspelt axis, not a bad file). Rows are sorted by axis values.
    """
    axes = list(axes)
    if len(set(axes)) != len(axes):
        raise ValueError(f"aggregate_runs: axes {axes} name a parameter twice")
    rows, skipped = _read_rows(run_paths)
    kinds = sorted({row["run_kind"] for row in rows})
    if len(kinds) > 1:
        raise ValueError(f"aggregate_runs: study {study_name!r} mixes run kinds {kinds}; a study file holds one kind")
    rows = _attach_axes(rows, axes, skipped)
    if skipped:
        listing = "; ".join(f"{path}: {reason}" for path, reason in skipped)
        warnings.warn(f"study {study_name!r}: skipped {len(skipped)} run file(s): {listing}",
                      UserWarning, stacklevel=2)
    rows.sort(key=lambda row: (tuple(_sort_key(v) for v in row["axes"]), row["run_id"]))
    ds = _study_dataset(rows, skipped, study_name=study_name, axes=axes, kind=kinds[0] if kinds else CONDUIT,
                        case_labels=dict(case_labels or {}), base_parameters=base_parameters)
    if study_runs is not None:
        ds.attrs[STUDY_RUNS_ATTR] = " ".join(sorted({str(rid) for rid in study_runs} | set(ds["run_id"].values.tolist())))
    return ds


def varying_parameters(parameters: Iterable[Mapping], first: Iterable[str] = ()) -> list[str]:
    """The axes of runs with these (nested) parameters: the dotted names in ``first`` that every
    run has, then every other parameter that all runs have and that differs between them
    (``schema_version`` never). Only parameters every run has can be coordinates (a run lacking
    one would be dropped), so one that exists in some scenes only is left to ``scene.name``."""
    flats = [flatten(p) for p in parameters]
    axes = [a for a in first if all(a in f for f in flats)]
    common = set.intersection(*(set(f) for f in flats)) if flats else set()
    for key in sorted(common - set(axes) - {"schema_version"}):
        if len({repr(f[key]) for f in flats}) > 1:
            axes.append(key)
    return axes


def _read_rows(run_paths) -> tuple[list[dict], list[tuple[str, str]]]:
    rows, skipped, seen = [], [], {}
    for path in run_paths:
        path = Path(path)
        try:
            summary = read_summary(path)
        except Exception as exc:  # a bad file must never stop the aggregation
            state = "missing" if isinstance(exc, FileNotFoundError) else "unreadable"
            skipped.append((str(path), f"{state}: {type(exc).__name__}: {exc}"))
            continue
        if not summary.complete:
            skipped.append((str(path), f"corrupt: {summary.problem}"))
            continue
        problem = _row_problem(summary)
        if problem:
            skipped.append((str(path), f"unreadable: {problem}"))
            continue
        if summary.run_id in seen:
            skipped.append((str(path), f"duplicate of run {summary.run_id} in {seen[summary.run_id]}"))
            continue
        seen[summary.run_id] = str(path)
        rows.append({"summary": summary, "run_id": summary.run_id, "run_kind": summary.run_kind,
                     "path": str(path), "flat": flatten(summary.parameters)})
    return rows, skipped


def _row_problem(summary: RunSummary) -> str:
    """Why a complete file cannot be a row ('' when it can): its kind, or a missing count (the
    float costs may be NaN, "unknown", in a run file; the counts are integers or absent)."""
    if summary.run_kind not in RESULTS_BY_KIND:
        return f"its run_kind {summary.run_kind!r} has no study-file layout"
    missing = [name for name in INT_COSTS if not math.isfinite(summary.costs[name])]
    return f"it lacks attribute(s) {missing}" if missing else ""


_MISSING = object()


def _attach_axes(rows: list[dict], axes: list[str], skipped: list) -> list[dict]:
    """Give each row its axis values; a row lacking one is skipped, an axis no row has raises."""
    found = defaultdict(int)
    kept = []
    for row in rows:
        values = [row["flat"].get(axis, _MISSING) for axis in axes]
        for axis, value in zip(axes, values):
            found[axis] += value is not _MISSING
        absent = [axis for axis, value in zip(axes, values) if value is _MISSING]
        if absent:
            skipped.append((row["path"], f"its parameters lack {absent}"))
            continue
        row["axes"] = [_scalar(axis, value) for axis, value in zip(axes, values)]
        kept.append(row)
    never = [axis for axis in axes if rows and found[axis] == 0]
    if never:
        known = sorted(rows[0]["flat"])
        raise ValueError(f"aggregate_runs: no run has parameter(s) {never}; known: {known}")
    return kept


def _scalar(axis: str, value):
    """Coordinates hold scalars; a list-valued parameter is labelled by its JSON text."""
    if isinstance(value, (Mapping, list, tuple)):
        return json.dumps(value, sort_keys=True)
    if value is None:
        return "null"
    return value


def _sort_key(value):
    """Numbers before text, so an axis that mixes both still sorts instead of raising."""
    if isinstance(value, (int, float, np.integer, np.floating)):
        return (0, float(value), "")
    return (1, 0.0, str(value))


def _axis_array(values: list) -> np.ndarray:
    """One dtype per axis: bool, int64, float64, or strings when the values are mixed."""
    if values and all(isinstance(v, (bool, np.bool_)) for v in values):
        return np.array(values, dtype=bool)
    numeric = all(isinstance(v, (int, float, np.integer, np.floating))
                  and not isinstance(v, (bool, np.bool_)) for v in values)
    if values and numeric:
        if all(isinstance(v, (int, np.integer)) for v in values):
            return np.array(values, dtype=np.int64)
        return np.array(values, dtype=np.float64)
    if not values:
        return np.array([], dtype=np.float64)
    return np.array([str(v) for v in values], dtype=str)


def _default_label(axes: list[str], values: list) -> str:
    parts = []
    for axis, value in zip(axes, values):
        text = f"{value:g}" if isinstance(value, float) else str(value)
        parts.append(f"{axis}={text}")
    return ", ".join(parts)


def _strings(values: list[str]) -> np.ndarray:
    return np.array(values, dtype=str) if values else np.array([], dtype=str)


def _result_vars(rows, kind: str) -> dict:
    """The kind's scalar results along ``run``: flags as int8, the rest float64."""
    if kind == CONDUIT:
        data_vars = {"flow_class": ("run", np.array([r["summary"].results["flow_class"] for r in rows], dtype=np.int8),
                                    flow_class_attrs())}
        names = FLOAT_RESULTS
    else:
        data_vars = {"numerically_failed": ("run", np.array([r["summary"].results["numerically_failed"] for r in rows],
                                                            dtype=np.int8),
                                            {"units": "1", "long_name": INFLOW_RESULTS["numerically_failed"][1]})}
        names = [name for name in INFLOW_RESULTS if name != "numerically_failed"]
    for name in names:
        units, long_name = RESULTS_BY_KIND[kind][name]
        data_vars[name] = ("run", np.array([r["summary"].results[name] for r in rows], dtype=np.float64),
                           {"units": units, "long_name": long_name})
    return data_vars


def _study_dataset(rows, skipped, *, study_name, axes, kind, case_labels, base_parameters) -> xr.Dataset:
    data_vars = _result_vars(rows, kind)
    for name, (units, long_name) in RUN_COSTS.items():
        dtype = np.int64 if name in INT_COSTS else np.float64
        data_vars[name] = ("run", np.array([r["summary"].costs[name] for r in rows], dtype=dtype),
                           {"units": units, "long_name": long_name})
    labels = [case_labels.get(r["run_id"], _default_label(axes, r["axes"])) for r in rows]
    columns = {"status": [r["summary"].status for r in rows],
               "failure_reason": [r["summary"].failure_reason for r in rows], "case": labels,
               "parameters": [json.dumps(r["summary"].parameters, sort_keys=True, separators=(",", ":"))
                              for r in rows]}
    columns.update({name: [r["summary"].provenance[name] for r in rows] for name in PROVENANCE_ATTRS})
    for name, long_name in RUN_LABELS.items():
        data_vars[name] = ("run", _strings(columns[name]), {"units": "1", "long_name": long_name})
    coords = {"run_id": ("run", _strings([r["run_id"] for r in rows]),
                         {"units": "1", "long_name": "content-hash identifier of the run"})}
    for i, axis in enumerate(axes):
        coords[axis_name(axis)] = ("run", _axis_array([r["axes"][i] for r in rows]),
                                   {"long_name": f"swept parameter {axis}", "parameter": axis})
    attrs = _study_attrs(study_name, axes, skipped, base_parameters, len(rows))
    attrs["run_kind"] = kind
    return xr.Dataset(data_vars, coords=coords, attrs=attrs)


def _study_attrs(study_name, axes, skipped, base_parameters, n_runs) -> dict:
    try:
        parameters_json = json.dumps(dict(base_parameters or {}), sort_keys=True,
                                     separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"aggregate_runs: base_parameters cannot be stored as strict JSON: {exc}") from None
    now = _utc_now()
    return {
        "Conventions": CONVENTIONS,
        "title": f"sphflow study {study_name}",
        "summary": f"Scalar results of the {n_runs} complete run(s) of study '{study_name}', one row per run.",
        "date_created": now,
        "history": f"{now} sphflow {_SPHFLOW_VERSION}: aggregated by sphflow.io.studyfile",
        "study": str(study_name),
        "axes": " ".join(axis_name(axis) for axis in axes),
        "parameters_json": parameters_json,
        "skipped_runs": json.dumps([{"path": p, "reason": r} for p, r in skipped]),
        "sphflow_version": _SPHFLOW_VERSION,
    }


# --------------------------------------------------------------------------- files


def write_study_file(ds: xr.Dataset, path: str | os.PathLike) -> Path:
    """Write the study dataset atomically (temporary file + rename), compressed like run files."""
    return write_netcdf_atomic(ds, path)


def read_study_file(path: str | os.PathLike) -> xr.Dataset:
    """The study dataset at ``path``, fully in memory, with the file closed."""
    return read_netcdf_loaded(path)


# --------------------------------------------------------------------------- grids


def unstack_onto(ds: xr.Dataset, dims: list[str]) -> xr.Dataset:
    """Put the runs onto a grid over ``dims`` (dotted paths or coordinate names).

    Grid points without a run get NaN (which turns ``flow_class`` into float). Two runs on
    the same grid point would be ambiguous, so they raise ``ValueError`` naming them: add the
    parameter that tells them apart to ``dims``, or select one of them first.
    """
    names = [axis_name(d) for d in dims]
    if not names or len(set(names)) != len(names):
        raise ValueError(f"unstack_onto: dims must be distinct and non-empty, got {list(dims)}")
    along_run = [name for name, coord in ds.coords.items() if coord.dims == ("run",)]
    absent = [name for name in names if name not in along_run]
    if absent:
        raise ValueError(f"unstack_onto: {absent} are not coordinates along 'run'; available: {along_run}")
    _check_unique(ds, names)
    if len(names) == 1:
        return ds.swap_dims({"run": names[0]}).sortby(names[0])
    return ds.set_index(run=names).unstack("run")


def _check_unique(ds: xr.Dataset, names: list[str]) -> None:
    points = defaultdict(list)
    ids = ds["run_id"].values if "run_id" in ds.coords else np.arange(ds.sizes["run"])
    columns = [ds[name].values.tolist() for name in names]
    for i, key in enumerate(zip(*columns)):
        points[key].append(str(ids[i]))
    clashes = {key: runs for key, runs in points.items() if len(runs) > 1}
    if clashes:
        text = "; ".join(f"({', '.join(map(str, key))}): runs {', '.join(runs)}" for key, runs in clashes.items())
        raise ValueError(f"unstack_onto: several runs share a grid point of ({', '.join(names)}): {text}; "
                         "add the parameter that tells them apart to dims, or select one run first")


__all__ = [
    "RUN_COSTS",
    "RUN_LABELS",
    "axis_name",
    "varying_parameters",
    "aggregate_runs",
    "write_study_file",
    "read_study_file",
    "unstack_onto",
]
