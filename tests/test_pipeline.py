"""``sphflow pipeline``: every study swept with the sweep's options, all files checked first, one report.

The runs are the fake runs of test_study_fakes (valid run files, no physics), so what is
asserted is bookkeeping: which runs were computed, in which order, and what stops the
pipeline. The real quick pipeline is the README's main job and CI's smoke test of physics.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from sphflow.cli import main
from test_study_fakes import fake_run  # noqa: F401  (importable by the run-function option)
from test_study_sweep import calls, setup_fakes
from test_study_spec import TWO_CASES as TWO, write_study

REPO = Path(__file__).resolve().parents[1]


def write_pipeline(root, studies, name="p"):
    """pipelines/NAME.toml under root, naming studies/*.toml relative to root (as in the repository)."""
    (root / "pipelines").mkdir(exist_ok=True)
    path = root / "pipelines" / f"{name}.toml"
    listed = ", ".join(f'"studies/{s}"' for s in studies)
    path.write_text(textwrap.dedent(f"""
        [pipeline]
        name = "{name}"
        studies = [{listed}]
    """))
    return path


def two_studies(root):
    """studies/a.toml (study "t") and studies/b.toml (study "u", same scene, other numerics)."""
    folder = root / "studies"
    folder.mkdir()
    write_study(folder, TWO, "a.toml")
    write_study(folder, TWO.replace('name = "t"', 'name = "u"') + "\n[numerics]\nalpha = 0.02\n", "b.toml")


def pipeline(path, out, *options):
    return main(["pipeline", str(path), "--executor", "serial", "--run-function", "test_study_fakes:fake_run",
                 "--out", str(out), *options])


def test_every_study_runs_then_one_report(tmp_path, monkeypatch, capsys):
    ledger = setup_fakes(monkeypatch, tmp_path)
    two_studies(tmp_path)
    out = tmp_path / "results"
    assert pipeline(write_pipeline(tmp_path, ["a.toml", "b.toml"]), out) == 0
    assert len(calls(ledger)) == 4 and len(set(calls(ledger))) == 4
    for study in ("t", "u"):
        assert len(list((out / study / "runs").glob("*.nc"))) == 2 and (out / study / "study.nc").is_file()
    assert (out / "report" / "report.html").is_file()
    # the same command again computes nothing: every run is complete
    assert pipeline(write_pipeline(tmp_path, ["a.toml", "b.toml"]), out) == 0
    assert len(calls(ledger)) == 4


def test_a_bad_study_file_stops_the_pipeline_before_any_run(tmp_path, monkeypatch, capsys):
    ledger = setup_fakes(monkeypatch, tmp_path)
    two_studies(tmp_path)
    bad = tmp_path / "studies" / "b.toml"
    bad.write_text(bad.read_text().replace("alpha = 0.02", "alpha = -1.0"))
    assert pipeline(write_pipeline(tmp_path, ["a.toml", "b.toml"]), tmp_path / "results") == 2
    err = capsys.readouterr().err
    assert "b.toml" in err and "alpha" in err and "-1" in err
    assert calls(ledger) == [] and not (tmp_path / "results").exists()


def test_dry_run_lists_every_study_and_computes_nothing(tmp_path, monkeypatch, capsys):
    ledger = setup_fakes(monkeypatch, tmp_path)
    two_studies(tmp_path)
    assert pipeline(write_pipeline(tmp_path, ["a.toml", "b.toml"]), tmp_path / "results", "--dry-run") == 0
    text = capsys.readouterr().out
    assert text.count("(missing)") == 4 and "would then build the report" in text
    assert calls(ledger) == [] and not (tmp_path / "results" / "report").exists()


def test_options_that_contradict_each_other_stop_before_any_run(tmp_path, monkeypatch, capsys):
    ledger = setup_fakes(monkeypatch, tmp_path)
    two_studies(tmp_path)
    path = write_pipeline(tmp_path, ["a.toml"])
    assert main(["pipeline", str(path), "--executor", "serial", "--workers", "2", "--out", str(tmp_path / "r")]) == 2
    assert "--workers" in capsys.readouterr().err and calls(ledger) == []


def interrupted_run(config, run_path, log_path, **kwargs):
    raise KeyboardInterrupt


def test_ctrl_c_stops_the_whole_pipeline(tmp_path, monkeypatch, capsys):
    ledger = setup_fakes(monkeypatch, tmp_path)
    two_studies(tmp_path)
    code = main(["pipeline", str(write_pipeline(tmp_path, ["a.toml", "b.toml"])), "--executor", "serial",
                 "--run-function", "test_pipeline:interrupted_run", "--out", str(tmp_path / "results")])
    assert code == 130
    text = capsys.readouterr().out
    assert "sweep" in text and "b.toml" not in text and "report" not in text
    assert calls(ledger) == []


@pytest.mark.parametrize("name", ["quick", "workstation", "paper"])
def test_shipped_pipelines_plan_without_error(name, capsys, monkeypatch):
    monkeypatch.chdir(REPO)  # a pipeline named without .toml is pipelines/NAME.toml of the current folder
    assert main(["pipeline", name, "--dry-run", "--executor", "serial"]) == 0
    text = capsys.readouterr().out
    assert "would then build the report" in text
    # the workstation pipeline's onset search adds probes beyond the listed runs, and says so in its total
    assert (f"pipeline {name}: plus the onset searches' probes" in text) == (name == "workstation")


def test_dry_run_total_counts_a_run_shared_by_two_studies_once(tmp_path, monkeypatch, capsys):
    setup_fakes(monkeypatch, tmp_path)
    two_studies(tmp_path)
    folder = tmp_path / "studies"
    write_study(folder, TWO.replace('name = "t"', 'name = "v"'), "c.toml")  # same runs as a.toml, other name
    assert pipeline(write_pipeline(tmp_path, ["a.toml", "c.toml"]), tmp_path / "results", "--dry-run") == 0
    text = capsys.readouterr().out
    assert "t: 2 run(s) to compute" in text and "v: 2 run(s) to compute" in text
    assert "in all, each shared run counted once: 2 run(s) to compute" in text


def test_a_pipeline_name_is_looked_up_in_the_project_folder(tmp_path, monkeypatch, capsys):
    """pipelines/NAME.toml of the current folder, or of --root: never of the package's location."""
    setup_fakes(monkeypatch, tmp_path)
    two_studies(tmp_path)
    write_pipeline(tmp_path, ["a.toml"], name="mine")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    options = ["--dry-run", "--executor", "serial", "--out", str(tmp_path / "results")]
    assert main(["pipeline", "mine", *options]) == 2
    assert f"{elsewhere / 'pipelines' / 'mine.toml'} does not exist" in capsys.readouterr().err
    assert main(["pipeline", "mine", "--root", str(tmp_path), *options]) == 0
    assert "would then build the report" in capsys.readouterr().out
    monkeypatch.chdir(tmp_path)
    assert main(["pipeline", "mine", *options]) == 0


def test_the_inflow_check_and_the_report_are_called_as_functions(tmp_path, monkeypatch, capsys):
    """inflow_check_dp: the 2D inflow check's function runs into RESULTS/check/inflow_2d, and an
    error it raises is printed as `sphflow check` prints it, with the report still built."""
    from sphflow.checks import inflow_2d

    ledger = setup_fakes(monkeypatch, tmp_path)
    two_studies(tmp_path)
    path = write_pipeline(tmp_path, ["a.toml"])
    path.write_text(path.read_text() + "inflow_check_dp = 0.004\n")
    seen = []
    monkeypatch.setattr(inflow_2d, "check", lambda out, dp: seen.append((out, dp)))
    out = tmp_path / "results"
    assert pipeline(path, out) == 0
    assert seen == [(out / "check" / "inflow_2d", 0.004)] and len(calls(ledger)) == 2
    assert (out / "t" / "report" / "report.html").is_file()

    def refuse(out, dp):
        raise ValueError(f"--dp = {dp} m is too fine for this machine's memory")

    monkeypatch.setattr(inflow_2d, "check", refuse)
    assert pipeline(path, out) == 2
    captured = capsys.readouterr()
    assert "sphflow: error: --dp = 0.004 m is too fine" in captured.err
    assert f"report over {out / 't'}" in captured.out
