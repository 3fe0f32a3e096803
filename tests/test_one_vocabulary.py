"""One vocabulary for results (issue 21, item 3): the flow classes are defined once
(sphflow.diagnostics.classify) and every consumer uses that definition; run files are read by
one reader (sphflow.io.runfile.read_summary); there is one ``flatten``; the report's table of
complete runs is the study file's."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import netCDF4
import numpy as np
import pytest
import xarray as xr

import sphflow
from sphflow.diagnostics import classify
from sphflow.diagnostics.classify import FLOW_CLASSES, HELICAL, NO_RESULT, UNSTABLE, class_name
from sphflow.io import aggregate_runs, read_summary, read_study_file, write_run_file, write_study_file
from sphflow.io.runfile import RESULTS, flow_class_attrs

PACKAGE = Path(sphflow.__file__).resolve().parent
RESULTS_DIR = PACKAGE.parent / "results"
OWNER = PACKAGE / "diagnostics" / "classify.py"


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        yield path, ast.parse(path.read_text(), filename=str(path))


def _mentions_flow_class(node: ast.AST) -> bool:
    return any(isinstance(n, ast.Name) and "flow_class" in n.id or isinstance(n, ast.Attribute) and
               "flow_class" in n.attr or isinstance(n, ast.Constant) and n.value == "flow_class"
               for n in ast.walk(node))


def test_the_flow_classes_are_defined_once():
    """No module but classify writes out a set of class names or compares a flow class with a bare code."""
    found = []
    for path, tree in _modules():
        if path == OWNER:
            continue
        for node in ast.walk(tree):
            if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
                names = [e.value for e in node.elts if isinstance(e, ast.Constant) and e.value in FLOW_CLASSES]
                if len(names) >= 2:
                    found.append(f"{path.relative_to(PACKAGE)}:{node.lineno}: the classes {names} written out")
            if isinstance(node, ast.Compare) and _mentions_flow_class(node):
                codes = [c.value for c in [node.left, *node.comparators]
                         if isinstance(c, ast.Constant) and type(c.value) is int and 0 <= c.value < len(FLOW_CLASSES)]
                if codes:
                    found.append(f"{path.relative_to(PACKAGE)}:{node.lineno}: a flow class compared with code {codes}")
    assert not found, "\n".join(found)


def test_every_consumer_uses_the_one_vocabulary():
    from sphflow.report import figures, onset_map
    from sphflow.study import resume

    assert flow_class_attrs()["flag_meanings"].split() == list(FLOW_CLASSES)
    assert flow_class_attrs()["flag_values"].tolist() == list(range(len(FLOW_CLASSES)))
    assert resume.class_name is class_name
    assert set(figures.CLASS_STYLE) == set(FLOW_CLASSES) | {NO_RESULT}
    assert set(onset_map.BOUNDING_NAMES) <= set(classify.CONCLUSIVE_NAMES)
    assert [class_name(v) for v in (0, 1.0, np.int8(3), 4)] == ["no_turning", "helical", "unstable", "inconclusive"]
    assert [class_name(v) for v in (None, math.nan, 1.5, 5, -1, "x")] == [NO_RESULT] * 6


def test_there_is_one_flatten():
    defined = [f"{path.relative_to(PACKAGE)}:{node.lineno}" for path, tree in _modules() for node in ast.walk(tree)
               if isinstance(node, ast.FunctionDef) and node.name.lstrip("_") == "flatten"]
    assert defined == [f"config.py:{_line_of('config.py', 'def flatten')}"]


def _line_of(name: str, text: str) -> int:
    return next(i for i, line in enumerate((PACKAGE / name).read_text().splitlines(), 1) if line.startswith(text))


@pytest.mark.parametrize("path", ["sensitivity_dp_delta_z_1p5dp/runs/257ceaf9707a.nc",
                                  "sensitivity_dp_delta_z_2dp/runs/577705e4e642.nc"], ids=["today", "old"])
def test_read_summary_reads_kept_run_files(path):
    """A run file of today's schema and one written before beta_invert and gauge_met existed."""
    path = RESULTS_DIR / path
    summary = read_summary(path)
    with xr.open_dataset(path) as ds:
        assert summary.run_id == ds.attrs["run_id"] == path.stem
        assert summary.complete and summary.problem == "" and summary.status == "complete"
        assert summary.run_kind == "conduit" and summary.parameters["scene"]["name"] == "pipe_bend"
        assert set(summary.results) == set(RESULTS)
        for name in RESULTS:
            if name in ds:
                assert summary.results[name] == pytest.approx(float(ds[name]), nan_ok=True), name
            else:
                assert name in summary.absent and math.isnan(summary.results[name])
        assert summary.flow_class == int(ds["flow_class"]) == HELICAL
        assert summary.costs["steps"] == ds.attrs["steps"] and summary.costs["wall_time_s"] == ds.attrs["wall_time_s"]
        assert summary.provenance["git_commit"] == ds.attrs["git_commit"]
    if "beta_invert" in summary.absent:  # written before 2026-12-17: it cannot say, so it counts as met
        assert "gauge_met" in summary.absent and summary.gauge_met
    else:
        # written after 2026-12-17 and before xi_std_error existed (2026-12-24)
        assert summary.absent == ("xi_std_error",) and summary.gauge_met == (summary.results["gauge_met"] == 1.0)


def test_read_summary_of_a_failed_and_of_a_missing_file(tmp_path):
    from test_report_synthetic import parameters, run_dataset

    path = write_run_file(run_dataset("f1", parameters(), UNSTABLE, np.nan, np.nan, failure="worker died",
                                      attrs={"status": "failed"}), tmp_path / "f1.nc")
    summary = read_summary(path)
    assert not summary.complete and "has status 'failed'" in summary.problem
    assert summary.status == "failed" and summary.failure_reason == "worker died" and summary.flow_class == UNSTABLE
    with pytest.raises(FileNotFoundError):
        read_summary(tmp_path / "none.nc")


def _small_study(folder: Path) -> Path:
    from test_report_synthetic import parameters, run_dataset

    (folder / "runs").mkdir(parents=True)
    paths = [write_run_file(run_dataset(rid, parameters(dp=dp), HELICAL, 22.0, 0.1), folder / "runs" / f"{rid}.nc")
             for rid, dp in (("a1", 0.006), ("a2", 0.007))]
    write_study_file(aggregate_runs(paths, study_name="s", axes=["numerics.dp"], case_labels={"a1": "first"}),
                     folder / "study.nc")
    return folder


def test_the_report_reads_the_study_file(tmp_path):
    """The table of complete runs is study.nc's: a value changed there (and only there) shows."""
    from sphflow.report.collect import load_study_results

    folder = _small_study(tmp_path / "s")
    ds = read_study_file(folder / "study.nc")
    ds["xi"].values[:] = [0.5, 0.6]
    write_study_file(ds, folder / "study.nc")
    study = load_study_results(folder)
    assert study.table.loc["a1", "xi"] == 0.5 and study.table.loc["a2", "xi"] == 0.6
    assert study.table.loc["a1", "case"] == "first" and study.table.loc["a2", "numerics.dp"] == 0.007
    assert study.table.loc["a1", "git_commit"] == "0123456789abcdef0123" and study.swept == ["numerics.dp"]
    assert not [n for n in study.notes if "rebuilt" in n] and set(study.datasets) == {"a1", "a2"}


def test_a_stale_study_file_is_rebuilt_by_the_sweeps_aggregation(tmp_path):
    from test_report_synthetic import parameters, run_dataset

    from sphflow.report.collect import load_study_results

    folder = _small_study(tmp_path / "s")
    write_run_file(run_dataset("a3", parameters(dp=0.0045), HELICAL, 23.0, 0.2), folder / "runs" / "a3.nc")
    study = load_study_results(folder)
    assert set(study.table.index) == {"a1", "a2", "a3"} and study.table.loc["a3", "xi"] == 0.2
    assert study.table.loc["a1", "case"] == "first"  # the old file's label is kept
    assert [n for n in study.notes if "does not list 1 complete run file(s) in runs/ (e.g. a3.nc)" in n]
    old = xr.Dataset({"flow_class": ("run", np.array([1], dtype=np.int8))}, coords={"run_id": ("run", ["a1"])})
    write_study_file(old, folder / "study.nc")  # a study file of before the parameters column
    study = load_study_results(folder)
    assert set(study.table.index) == {"a1", "a2", "a3"}
    assert [n for n in study.notes if "predates the runs' parameters" in n]
    with netCDF4.Dataset(folder / "study.nc") as nc:  # the report never writes study.nc
        assert "parameters" not in nc.variables
