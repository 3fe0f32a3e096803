"""Restart files (sphflow.io.checkpoint): a run killed part-way, run again, ends as if it had
never been stopped.

Tolerance: none. With the same numba thread count and the same compiled kernels a resumed run
repeats the same floating-point operations in the same order, so every recorded series and
result must be bit-identical to the uninterrupted run's. Anything the checkpoint forgot (a
counter, the sample clock, the inflow buffer, the gauge controller, the steady-state detector)
shows up as a difference. The runs are the tiny pipe bend of test_runner (about 2 s each).

"The same compiled kernels": a process that compiles the kernels itself and one that loads
them from numba's cache differ at round-off level (measured: 1.1e-10 m in a surface elevation
after 0.3 s of this run; numba/numba#10617 reports parallel code from the cache optimised
differently from a fresh compile), so a run killed in a subprocess is compared with an
uninterrupted run of a subprocess, which both load the cache the in-process fixture wrote.
"""

import json
import os
import pickle
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from sphflow.config import run_id
from sphflow.io import checkpoint as ckpt
from sphflow.io.runfile import read_run_file
from sphflow.run import run_one
from sphflow.run.recorder import Recorder
from sphflow.scenefile import load_scene_file
from test_runner import tiny_bend

#: Attributes that differ between two runs of the same physics (when and how fast it ran).
RUN_SPECIFIC = {"wall_time_s", "cpu_time_s", "particle_steps_per_second", "resumed_at_s", "date_created",
                "history"}

TINY_SCENE = """
[scene]
name = "pipe_bend"
upstream_length = 0.3
downstream_length = 0.2
gauge_distance = 0.1
h0_over_D = 0.6
froude = 3.0

[fluid]
sound_speed = 35.0

[numerics]
dp = 0.02

[time]
t_end = 0.3
output_interval = 0.01
stop_when_steady = false
"""


def assert_same_run(a, b):
    assert set(a.data_vars) == set(b.data_vars)
    for name in a.data_vars:
        assert np.array_equal(a[name].values, b[name].values, equal_nan=True), name
    assert set(a.attrs) == set(b.attrs)
    for key in set(a.attrs) - RUN_SPECIFIC:
        assert a.attrs[key] == b.attrs[key], key


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    path = tmp_path_factory.mktemp("whole") / "run.nc"
    run_one(tiny_bend(), path, log_path=path.with_suffix(".log"), checkpoint_every=0)
    ds = read_run_file(path)
    return ds, gauge_lines(path.with_suffix(".log"))


def gauge_lines(log_path):
    """The gauge-match lines of a run log without their time stamps."""
    return {line.split("  ", 1)[1] for line in log_path.read_text().splitlines() if "  gauge match" in line}


@pytest.fixture(scope="module")
def uninterrupted_cli(tmp_path_factory, uninterrupted):
    """The same run by ``python -m sphflow run`` (after the in-process fixture has filled the cache)."""
    folder = tmp_path_factory.mktemp("whole_cli")
    (folder / "tiny.toml").write_text(TINY_SCENE)
    done = subprocess.run([sys.executable, "-m", "sphflow", "run", str(folder / "tiny.toml"), "--out", str(folder),
                           "--checkpoint-every", "0"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return read_run_file(folder / f"{uninterrupted[0].attrs['run_id']}.nc")


def test_a_run_interrupted_after_a_checkpoint_resumes_to_the_same_result(tmp_path, monkeypatch, uninterrupted):
    uninterrupted, whole_gauge_lines = uninterrupted
    path = tmp_path / "run.nc"
    restart = ckpt.checkpoint_path(path)
    original = Recorder.should_stop
    seen = {}

    def interrupt_after_a_checkpoint(self, sim):
        # A Ctrl-C 20 steps after the first checkpoint: those steps are lost and must be redone.
        info = ckpt.checkpoint_info(restart)
        if info is not None:
            seen.setdefault("steps", info["steps"])
            if sim.steps >= seen["steps"] + 20:
                raise KeyboardInterrupt
        return original(self, sim)

    monkeypatch.setattr(Recorder, "should_stop", interrupt_after_a_checkpoint)
    with pytest.raises(KeyboardInterrupt):
        run_one(tiny_bend(), path, log_path=tmp_path / "run.log", checkpoint_every=0.2)
    assert not path.exists() and restart.exists()
    header = ckpt.checkpoint_info(restart)
    assert header["run_id"] == run_id(tiny_bend()) and 0 < header["simulated_time_s"] < 0.3
    monkeypatch.setattr(Recorder, "should_stop", original)

    run_one(tiny_bend(), path, log_path=tmp_path / "run.log", checkpoint_every=0.2)
    resumed = read_run_file(path)
    assert json.loads(resumed.attrs["resumed_at_s"]) == [header["simulated_time_s"]]
    assert_same_run(resumed, uninterrupted)
    assert not restart.exists()  # the run file replaces it
    log = (tmp_path / "run.log").read_text()
    assert f"resumed from {restart} at t = {header['simulated_time_s']:.4f}" in log
    assert gauge_lines(tmp_path / "run.log") == whole_gauge_lines  # the resumed controller's decisions


def test_sphflow_run_killed_with_sigkill_resumes_when_run_again(tmp_path, uninterrupted_cli):
    uninterrupted = uninterrupted_cli
    scene = tmp_path / "tiny.toml"
    scene.write_text(TINY_SCENE)
    rid = run_id(load_scene_file(scene, {}))
    assert rid == uninterrupted.attrs["run_id"]
    out = tmp_path / "out"
    command = [sys.executable, "-m", "sphflow", "run", str(scene), "--out", str(out), "--checkpoint-every", "0.2"]
    restart = ckpt.checkpoint_path(out / f"{rid}.nc")
    first = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = time.monotonic() + 300
    while not restart.exists() and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)
    assert first.poll() is None, "the run ended before it could be killed"
    os.killpg(first.pid, signal.SIGKILL)
    first.wait()
    assert not (out / f"{rid}.nc").exists() and restart.exists()

    second = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stderr
    assert "resumed          from checkpoints at t = " in second.stdout
    resumed = read_run_file(out / f"{rid}.nc")
    assert len(json.loads(resumed.attrs["resumed_at_s"])) == 1
    assert_same_run(resumed, uninterrupted)
    assert not restart.exists()


def test_a_checkpoint_of_another_run_or_version_or_a_damaged_one_is_ignored_with_the_reason(tmp_path, monkeypatch):
    path = tmp_path / "x.checkpoint"
    ckpt.write_checkpoint(path, "aaaaaaaaaaaa", {"state": 1}, simulated_time_s=0.5)
    assert ckpt.read_checkpoint(path, "aaaaaaaaaaaa") == ({"state": 1}, "")
    payload, why = ckpt.read_checkpoint(path, "bbbbbbbbbbbb")
    assert payload is None and "run_id is 'aaaaaaaaaaaa'" in why and "'bbbbbbbbbbbb'" in why

    monkeypatch.setattr(ckpt, "package_versions", lambda: {"sphflow_version": "9.9"})
    payload, why = ckpt.read_checkpoint(path, "aaaaaaaaaaaa")
    assert payload is None and "sphflow_version" in why and "'9.9'" in why
    monkeypatch.undo()
    monkeypatch.setattr(ckpt, "source_digest", lambda: "0123456789abcdef")  # an edited solver
    payload, why = ckpt.read_checkpoint(path, "aaaaaaaaaaaa")
    assert payload is None and "source_digest" in why
    monkeypatch.undo()

    path.write_bytes(path.read_bytes()[:-20])  # truncated, as by a full disk
    payload, why = ckpt.read_checkpoint(path, "aaaaaaaaaaaa")
    assert payload is None and "cannot be read" in why
    path.write_bytes(b"not a pickle")
    assert ckpt.read_checkpoint(path, "aaaaaaaaaaaa")[0] is None
    assert ckpt.checkpoint_info(path) is None
    assert ckpt.read_checkpoint(tmp_path / "none.checkpoint", "aaaaaaaaaaaa") == (None, "")


def test_the_source_digest_follows_the_python_source_only(tmp_path):
    package = tmp_path / "pkg"
    (package / "sub").mkdir(parents=True)
    (package / "a.py").write_text("x = 1\n")
    (package / "sub" / "b.py").write_text("y = 2\n")
    digest = ckpt.folder_digest(package)
    (package / "README.md").write_text("docs change\n")
    (package / "sub" / "c.pyc").write_bytes(b"compiled")
    assert ckpt.folder_digest(package) == digest
    (package / "sub" / "b.py").write_text("y = 3\n")  # an edit, committed or not
    assert ckpt.folder_digest(package) != digest
    (package / "sub" / "b.py").write_text("y = 2\n")
    (package / "sub" / "b.py").rename(package / "b.py")  # same content, moved
    assert ckpt.folder_digest(package) != digest
    assert len(ckpt.source_digest()) == 16


def test_a_failed_write_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    path = tmp_path / "x.checkpoint"
    ckpt.write_checkpoint(path, "aaaaaaaaaaaa", {"state": 1})

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pickle, "dump", full_disk)
    with pytest.raises(OSError):
        ckpt.write_checkpoint(path, "aaaaaaaaaaaa", {"state": 2})
    monkeypatch.undo()
    assert ckpt.read_checkpoint(path, "aaaaaaaaaaaa") == ({"state": 1}, "")
    assert [p.name for p in tmp_path.iterdir()] == ["x.checkpoint"]  # no temporary file left


def test_a_stale_checkpoint_is_ignored_and_the_run_starts_over(tmp_path, uninterrupted):
    uninterrupted = uninterrupted[0]
    path = tmp_path / "run.nc"
    ckpt.write_checkpoint(ckpt.checkpoint_path(path), "aaaaaaaaaaaa", {"state": 1}, simulated_time_s=0.2)
    run_one(tiny_bend(), path, log_path=tmp_path / "run.log", checkpoint_every=0)
    ds = read_run_file(path)
    assert json.loads(ds.attrs["resumed_at_s"]) == []
    assert_same_run(ds, uninterrupted)
    assert "ignored: its run_id is 'aaaaaaaaaaaa'" in (tmp_path / "run.log").read_text()
    assert not ckpt.checkpoint_path(path).exists()


def test_a_negative_checkpoint_interval_is_refused_before_any_compute(tmp_path):
    with pytest.raises(ValueError, match=r"checkpoint_every = -1\.0 is out of range: allowed >= 0"):
        run_one(tiny_bend(), tmp_path / "run.nc", checkpoint_every=-1.0)
    assert list(tmp_path.iterdir()) == []
    from sphflow.cli import main

    assert main(["run", "studies/scenes/calibration_helical.toml", "--out", str(tmp_path),
                 "--checkpoint-every", "-5"]) == 2
    assert list(tmp_path.iterdir()) == []


def test_an_interrupted_sweep_says_it_will_resume_and_does(tmp_path, monkeypatch, capsys, uninterrupted):
    from sphflow.cli import main

    uninterrupted = uninterrupted[0]
    (tmp_path / "tiny.toml").write_text(TINY_SCENE)
    study = tmp_path / "study.toml"
    study.write_text('[study]\nname = "t"\nscene = "tiny.toml"\n\n[[case]]\nname = "tiny"\n')
    out = tmp_path / "results"
    rid = uninterrupted.attrs["run_id"]
    run_path = out / "t" / "runs" / f"{rid}.nc"
    original = Recorder.should_stop

    def interrupt_after_a_checkpoint(self, sim):
        if ckpt.checkpoint_path(run_path).exists():
            raise KeyboardInterrupt
        return original(self, sim)

    monkeypatch.setattr(Recorder, "should_stop", interrupt_after_a_checkpoint)
    common = ["--executor", "serial", "--out", str(out), "--checkpoint-every", "0.2"]
    assert main(["sweep", str(study), *common]) == 130
    monkeypatch.setattr(Recorder, "should_stop", original)
    assert not run_path.exists()
    capsys.readouterr()
    assert main(["sweep", str(study), "--dry-run", "--out", str(out)]) == 0
    assert f"{rid}  tiny  (missing; resumes from its checkpoint at t = " in capsys.readouterr().out
    assert main(["sweep", str(study), *common]) == 0
    resumed = read_run_file(run_path)
    assert len(json.loads(resumed.attrs["resumed_at_s"])) == 1
    assert_same_run(resumed, uninterrupted)
    assert main(["sweep", str(study), *common[:-2], "--checkpoint-every", "-1"]) == 2


def test_sigterm_stops_sphflow_run_at_a_step_end_with_a_checkpoint_and_it_resumes(tmp_path, uninterrupted_cli):
    """What a batch scheduler's time limit does: SIGTERM, then SIGKILL after a grace period.
    The periodic interval is longer than the run, so the only checkpoint is the one SIGTERM asks for."""
    uninterrupted = uninterrupted_cli
    scene = tmp_path / "tiny.toml"
    scene.write_text(TINY_SCENE)
    rid = uninterrupted.attrs["run_id"]
    out = tmp_path / "out"
    command = [sys.executable, "-m", "sphflow", "run", str(scene), "--out", str(out), "--checkpoint-every", "3600"]
    log, restart = out / f"{rid}.log", ckpt.checkpoint_path(out / f"{rid}.nc")
    first = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 300
    while first.poll() is None and time.monotonic() < deadline and not log.exists():
        time.sleep(0.02)  # the log's start line: the scene is built and the first steps follow (about 2 s in all)
    time.sleep(0.3)
    assert first.poll() is None, "the run ended before it could be stopped"
    first.send_signal(signal.SIGTERM)
    _, err = first.communicate(timeout=60)
    assert first.returncode == 130, err
    assert "stopped by SIGTERM at t = " in err and "run it again to go on" in err
    assert restart.exists() and not (out / f"{rid}.nc").exists()
    assert "stopped by SIGTERM" in log.read_text()
    stopped_at = ckpt.checkpoint_info(restart)["simulated_time_s"]

    second = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stderr
    resumed = read_run_file(out / f"{rid}.nc")
    assert json.loads(resumed.attrs["resumed_at_s"]) == [stopped_at]
    assert_same_run(resumed, uninterrupted)


def test_a_signal_the_process_ignores_stays_ignored_and_handlers_are_restored():
    from sphflow.run.stop_signals import StopSignals

    before = signal.getsignal(signal.SIGTERM)
    previous_int = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with StopSignals() as signals:
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) == signals._handle
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.01)
            assert signals.received == "SIGTERM"
            with pytest.raises(KeyboardInterrupt, match="SIGTERM, then SIGTERM: stopped at once"):
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.01)
        assert signal.getsignal(signal.SIGTERM) == before
    finally:
        signal.signal(signal.SIGINT, previous_int)
