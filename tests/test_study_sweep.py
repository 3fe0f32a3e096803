"""Sweeps with the serial executor: resume, corrupt files, --force, --retry-failed, retries, CLI.

A complete run file is the only record that a run is done: a rerun must skip it, redo a
missing or corrupt one, never replace a complete one unless forced, re-run unstable ones only
when asked, and count infrastructure failures (exceptions) as failed after the retries.
"""

from __future__ import annotations

import io
import os

import xarray as xr

from sphflow.study import load_study, sweep
from sphflow.study.cli import main
from sphflow.study.progress import Progress
from test_study_fakes import broken_run, fake_run, fake_run_no_unsafe, flaky_run
from test_study_spec import HEAD, write_study

FOUR = HEAD + """
    [[grid]]
    name = "pair"
    scene.h0_over_D = [0.6]
    scene.froude = [1.5, 3.0]
    [[grid]]
    name = "pair"
    scene.h0_over_D = [0.4]
    scene.froude = [2.0, 3.4]
"""


def quiet() -> Progress:
    return Progress("t", stream=io.StringIO(), tty=False)


def calls(ledger) -> list[str]:
    return [line.split()[0] for line in ledger.read_text().splitlines()] if ledger.exists() else []


def setup_fakes(monkeypatch, tmp_path):
    monkeypatch.setenv("SPHFLOW_FAKE_SLEEP", "0")
    ledger = tmp_path / "ledger.txt"
    monkeypatch.setenv("SPHFLOW_FAKE_LEDGER", str(ledger))
    return ledger


def test_rerun_skips_complete_and_redoes_missing_and_corrupt_runs(tmp_path, monkeypatch):
    ledger = setup_fakes(monkeypatch, tmp_path)
    study = load_study(write_study(tmp_path, FOUR))
    out = tmp_path / "results"
    first = sweep(study, out, run_function=fake_run, progress=quiet())
    assert first.exit_code == 0 and sorted(calls(ledger)) == sorted(r.run_id for r in study.runs)
    runs = out / "t" / "runs"
    ds = xr.open_dataset(out / "t" / "study.nc")
    assert ds.sizes["run"] == 4 and set(ds.case.values) == {r.label for r in study.runs}
    assert list(ds.flow_class.sortby(ds.scene__froude).values) == [0, 0, 1, 1]

    corrupt, missing, kept = study.runs[0].run_id, study.runs[1].run_id, study.runs[2].run_id
    (runs / f"{corrupt}.nc").write_bytes(b"CDF\x01 half-written")
    (runs / f"{missing}.nc").unlink()
    before = (runs / f"{kept}.nc").stat()
    ledger.unlink()
    second = sweep(study, out, run_function=fake_run, progress=quiet())
    assert sorted(calls(ledger)) == sorted([corrupt, missing])
    assert second.decisions[corrupt][1].reason.startswith("corrupt")
    assert second.decisions[missing][1].reason == "missing"
    assert second.decisions[kept][1].action == "skip"
    after = (runs / f"{kept}.nc").stat()
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)

    ledger.unlink()
    sweep(study, out, run_function=fake_run, force=True, match=["pair/h0_over_D=0.4*"], progress=quiet())
    assert sorted(calls(ledger)) == sorted(r.run_id for r in study.runs[2:])  # --force, only the matched ones


def test_retry_failed_reruns_only_unstable_runs(tmp_path, monkeypatch):
    ledger = setup_fakes(monkeypatch, tmp_path)
    study = load_study(write_study(tmp_path, HEAD + "[grid]\nnumerics.courant = [0.3, 0.9]\n"))
    out = tmp_path / "results"
    first = sweep(study, out, run_function=fake_run, progress=quiet())
    unstable = [o.run_id for o in first.outcomes.values() if o.flow_class == 3]
    assert len(unstable) == 1 and first.exit_code == 0  # a physically failed run is a result
    ledger.unlink()
    sweep(study, out, run_function=fake_run, progress=quiet())
    assert calls(ledger) == []
    sweep(study, out, run_function=fake_run, retry_failed=True, progress=quiet())
    assert calls(ledger) == unstable


def test_runs_complete_in_another_study_are_copied_not_recomputed(tmp_path, monkeypatch):
    ledger = setup_fakes(monkeypatch, tmp_path)
    out = tmp_path / "results"
    a = load_study(write_study(tmp_path, HEAD + "[grid]\nnumerics.alpha = [0.0, 0.1]\n", "a.toml"))
    b_text = HEAD.replace('name = "t"', 'name = "b"') + "[grid]\nnumerics.alpha = [0.1, 0.2]\n"
    b = load_study(write_study(tmp_path, b_text, "b.toml"))
    sweep(a, out, run_function=fake_run, progress=quiet())
    ledger.unlink()
    result = sweep(b, out, run_function=fake_run, progress=quiet())
    assert len(calls(ledger)) == 1
    assert [d.action for _, d in result.decisions.values()].count("reuse") == 1
    assert len(list((out / "b" / "runs").glob("*.nc"))) == 2


def test_a_changed_study_reports_its_own_runs_not_those_of_its_earlier_version(tmp_path, monkeypatch):
    """A study edited and swept again into the same folder leaves its earlier runs in runs/; the
    report shows the runs of the study as last swept (a partial --match sweep included) and names
    the others, never a map mixing the two versions."""
    from sphflow.report.collect import load_study_results

    setup_fakes(monkeypatch, tmp_path)
    out = tmp_path / "results"
    before = load_study(write_study(tmp_path, FOUR, "v1.toml"))
    sweep(before, out, run_function=fake_run, progress=quiet())
    after = load_study(write_study(tmp_path, FOUR.replace("[1.5, 3.0]", "[1.5, 2.5]"), "v2.toml"))
    sweep(after, out, run_function=fake_run, match=["pair/h0_over_D=0.6*"], progress=quiet())
    dropped = {r.run_id for r in before.runs} - {r.run_id for r in after.runs}
    assert len(dropped) == 1 and len(list((out / "t" / "runs").glob("*.nc"))) == 5

    study = load_study_results(out / "t")
    assert set(study.table.index) == {r.run_id for r in after.runs} and set(study.datasets) == set(study.table.index)
    assert [n for n in study.notes if f"{dropped.pop()}.nc (complete)" in n and "another version of the study" in n]
    assert not [n for n in study.notes if "rebuilt" in n]
    assert set(xr.open_dataset(out / "t" / "study.nc").attrs["study_runs"].split()) == {r.run_id for r in after.runs}


def test_infrastructure_failures_are_retried_then_reported(tmp_path, monkeypatch):
    setup_fakes(monkeypatch, tmp_path)
    study = load_study(write_study(tmp_path, HEAD + "[grid]\nnumerics.alpha = [0.0]\n"))
    out = tmp_path / "results"
    assert sweep(study, out, run_function=flaky_run, progress=quiet()).exit_code == 0  # 1st try fails, retry works
    rid = study.runs[0].run_id
    assert "simulated lost mount" in (out / "t" / "logs" / f"{rid}.log").read_text()
    progress = quiet()
    result = sweep(study, out, run_function=broken_run, force=True, progress=progress)
    assert result.exit_code == 1 and result.failed[0].message == "RuntimeError: simulated broken node"
    assert "failed: RuntimeError: simulated broken node" in progress.stream.getvalue()
    assert (out / "t" / "runs" / f"{rid}.nc").exists()  # --force never removed the complete file


def test_unsafe_runs_need_a_run_function_that_accepts_the_opt_in(tmp_path, monkeypatch):
    setup_fakes(monkeypatch, tmp_path)
    body = HEAD + "[[case]]\nname = 'slow'\nfluid.sound_speed = 15.0\nallow_unsafe = ['fluid.sound_speed']\n"
    study = load_study(write_study(tmp_path, body))
    refused = sweep(study, tmp_path / "r1", run_function=fake_run_no_unsafe, progress=quiet())
    assert refused.exit_code == 1 and "accepts allow_unsafe=" in refused.failed[0].message
    passed = sweep(study, tmp_path / "r2", run_function=fake_run, progress=quiet())
    assert passed.exit_code == 0
    log = tmp_path / "r2" / "t" / "logs" / f"{study.runs[0].run_id}.log"
    assert "allow_unsafe=('fluid.sound_speed',)" in log.read_text()


def test_cli_dry_run_writes_nothing_and_a_serial_sweep_finishes(tmp_path, monkeypatch, capsys):
    ledger = setup_fakes(monkeypatch, tmp_path)
    path = write_study(tmp_path, FOUR)
    out = tmp_path / "results"
    assert main(["sweep", str(path), "--dry-run", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("run    ") == 4 and "pair/h0_over_D=0.4,froude=3.4" in printed
    assert not out.exists()
    common = ["--executor", "serial", "--out", str(out), "--run-function", "test_study_fakes:fake_run"]
    assert main(["sweep", str(path), *common]) == 0
    assert len(calls(ledger)) == 4 and (out / "t" / "study.nc").exists()
    assert "4 computed" in capsys.readouterr().out
    assert main(["sweep", str(path), *common]) == 0
    assert "0 computed, 4 already complete" in capsys.readouterr().out


def test_cli_rejects_bad_options_and_files_before_computing(tmp_path, capsys):
    path = write_study(tmp_path, FOUR)
    assert main(["sweep", str(path), "--executor", "serial", "--workers", "2"]) == 2
    assert "--workers sizes the local dask cluster" in capsys.readouterr().err
    assert main(["sweep", str(path), "--workers", "0"]) == 2
    assert "--workers = 0 is out of range" in capsys.readouterr().err
    bad = write_study(tmp_path, HEAD + "[grid]\nnumerics.alpha = [-1.0]\n", "bad.toml")
    assert main(["sweep", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "numerics.alpha = -1.0 is out of range" in err
    assert not (tmp_path / "o").exists()


def test_progress_line_rewrites_on_a_terminal_and_prints_changes_elsewhere():
    ticks = iter(range(100))
    tty = Progress("s", stream=io.StringIO(), tty=True, clock=lambda: next(ticks))
    tty.add(2)
    tty.show()
    tty.finished("complete", 1)
    tty.show()
    tty.close()
    text = tty.stream.getvalue()
    assert text.startswith("\rs: done 0/2") and "\rs: done 1/2, running 0, failed 0, skipped 0, ETA 0:00:01" in text
    assert text.endswith("\n") and text.count("\n") == 1
    plain = Progress("s", stream=io.StringIO(), tty=False, clock=lambda: 0.0)
    plain.add(1)
    plain.show()
    plain.show()  # no change: no new line
    plain.finished("failed")
    plain.show()
    lines = plain.stream.getvalue().splitlines()
    assert lines == ["s: done 0/1, running 0, failed 0, skipped 0, ETA ?",
                     "s: done 0/1, running 0, failed 1, skipped 0, ETA 0:00:00"]
    assert "\r" not in plain.stream.getvalue() and os.linesep == "\n"
