"""Sweeps on a real dask LocalCluster (2 worker processes, 1 thread each) and killed clients.

Most tests use the cheap fake run of tests/test_study_fakes.py (a short sleep, then a valid
run file, with a ledger of which process ran what), so that they can check the machinery
exactly: a study completes on the cluster; a worker killed in the middle of a run does not lose
that run, which is started again on a live worker; a sweep whose client is killed (SIGINT, or
SIGKILL with nothing left to clean up) leaves no half-written file that counts as done, and the
rerun computes exactly the runs that are not complete. The last two run the real solver on the
workers (tiny coarse pipe bends, a few seconds each): a four-run study, and a worker killed in the
middle of a real run.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sphflow.io.runfile import run_file_status
from sphflow.study import DaskExecutor, load_study, sweep
from sphflow.study.progress import Progress
from test_study_fakes import fake_run
from test_study_spec import HEAD, write_study
from test_study_sweep import quiet

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent

SIX = HEAD + """
    [grid]
    scene.h0_over_D = [0.5, 0.6]
    scene.froude = [1.5, 2.2, 3.0]
"""
FOUR = HEAD + "[grid]\nnumerics.alpha = [0.0, 0.01, 0.1, 0.2]\n"


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """One local cluster for the module; workers inherit the fake's settings at spawn."""
    ledger = tmp_path_factory.mktemp("dask") / "ledger.txt"
    saved = {k: os.environ.get(k) for k in ("SPHFLOW_FAKE_SLEEP", "SPHFLOW_FAKE_LEDGER")}
    os.environ["SPHFLOW_FAKE_SLEEP"] = "0.5"
    os.environ["SPHFLOW_FAKE_LEDGER"] = str(ledger)
    executor = DaskExecutor(workers=2, threads_per_worker=1, dashboard_address=None, run_function=fake_run,
                            checkpoint_every=123.0)
    try:
        yield executor, ledger
    finally:
        executor.close()
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def ledger_lines(ledger: Path) -> list[tuple[str, int]]:
    if not ledger.exists():
        return []
    return [(rid, int(pid)) for rid, pid in (line.split() for line in ledger.read_text().splitlines())]


def test_four_run_study_completes_on_a_local_cluster(cluster, tmp_path):
    executor, ledger = cluster
    assert executor.slots == 2 and executor.one_run_per_worker
    study = load_study(write_study(tmp_path, FOUR))
    result = sweep(study, tmp_path / "results", executor=executor, progress=quiet())
    assert result.exit_code == 0
    assert sorted(o.state for o in result.outcomes.values()) == ["complete"] * 4
    for spec in study.runs:
        assert run_file_status(tmp_path / "results" / "t" / "runs" / f"{spec.run_id}.nc")[0] == "complete"
    pids = {pid for rid, pid in ledger_lines(ledger) if rid in {r.run_id for r in study.runs}}
    assert len(pids) == 2  # both worker processes ran runs
    assert (tmp_path / "results" / "t" / "study.nc").exists()
    log = tmp_path / "results" / "t" / "logs" / f"{study.runs[0].run_id}.log"
    assert "checkpoint_every=123.0" in log.read_text()  # the executor's interval reaches the worker's run


def test_a_worker_killed_mid_run_does_not_lose_the_run(cluster, tmp_path):
    executor, ledger = cluster
    study = load_study(write_study(tmp_path, FOUR.replace("0.0, 0.01, 0.1, 0.2", "0.3, 0.4, 0.5, 0.6")))
    ids = {r.run_id for r in study.runs}
    killed: list[tuple[str, int]] = []

    def kill_first_started():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            started = [(rid, pid) for rid, pid in ledger_lines(ledger) if rid in ids]
            if started:
                os.kill(started[0][1], signal.SIGKILL)  # the worker process running that run
                killed.append(started[0])
                return
            time.sleep(0.05)

    killer = threading.Thread(target=kill_first_started)
    killer.start()
    result = sweep(study, tmp_path / "results", executor=executor, progress=quiet())
    killer.join()
    assert killed, "no run started within 60 s"
    assert result.exit_code == 0, [o.message for o in result.failed]
    for rid in ids:
        assert run_file_status(tmp_path / "results" / "t" / "runs" / f"{rid}.nc")[0] == "complete"
    attempts = [rid for rid, _ in ledger_lines(ledger) if rid == killed[0][0]]
    assert len(attempts) == 2  # the killed run was started again on a live worker


def sweep_in_subprocess(study: Path, out: Path, ledger: Path, sleep: float, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, SPHFLOW_FAKE_SLEEP=str(sleep), SPHFLOW_FAKE_LEDGER=str(ledger), SPHFLOW_FAKE_JUNK="1",
               PYTHONPATH=os.pathsep.join([str(TESTS), str(REPO), os.environ.get("PYTHONPATH", "")]))
    command = [sys.executable, "-m", "sphflow.study", "sweep", str(study), "--out", str(out),
               "--run-function", "test_study_fakes:fake_run", *extra]
    # SIGINT back to its default in the child: a test run started in the background (nohup,
    # "cmd &" in a script) inherits SIGINT ignored, and Python then never raises KeyboardInterrupt
    return subprocess.Popen(command, env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            start_new_session=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def wait_for_runs(runs: Path, proc: subprocess.Popen, complete: int, corrupt: int, timeout: float = 60) -> None:
    """Until ``complete`` runs are done and ``corrupt`` runs are half-written at their final name."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"the sweep ended early: {proc.stdout.read().decode()}")
        states = [run_file_status(p)[0] for p in runs.glob("*.nc")] if runs.is_dir() else []
        if states.count("complete") >= complete and states.count("corrupt") >= corrupt:
            return
        time.sleep(0.05)
    pytest.fail(f"not {complete} runs complete and {corrupt} half-written after {timeout} s")


def end_group(proc: subprocess.Popen) -> None:
    """Whatever the killed client left running in its session goes too (ids from our own Popen)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def check_rerun_finishes_exactly_the_rest(study_path: Path, out: Path, ledger: Path, monkeypatch) -> None:
    study = load_study(study_path)
    runs = out / "t" / "runs"
    states = {r.run_id: run_file_status(runs / f"{r.run_id}.nc")[0] for r in study.runs}
    assert "complete" in states.values() and set(states.values()) - {"complete"}, states
    assert "corrupt" in states.values()  # the half-written files at the final name ...
    unfinished = sorted(rid for rid, state in states.items() if state != "complete")
    before = len(ledger_lines(ledger))
    monkeypatch.setenv("SPHFLOW_FAKE_SLEEP", "0")
    monkeypatch.setenv("SPHFLOW_FAKE_LEDGER", str(ledger))
    monkeypatch.delenv("SPHFLOW_FAKE_JUNK", raising=False)
    with open(os.devnull, "w") as quiet:
        result = sweep(study, out, run_function=fake_run, progress=Progress("t", stream=quiet))
    assert result.exit_code == 0
    assert sorted(rid for rid, _ in ledger_lines(ledger)[before:]) == unfinished  # ... are redone, nothing else
    assert all(run_file_status(runs / f"{r.run_id}.nc")[0] == "complete" for r in study.runs)


def test_sigint_to_the_client_then_rerun_finishes_only_the_missing_runs(tmp_path, monkeypatch):
    path = write_study(tmp_path, SIX)
    out, ledger = tmp_path / "results", tmp_path / "ledger.txt"
    # 2 s runs: the 0.8 s grace a worker gets on Ctrl-C cannot finish a half-written one
    proc = sweep_in_subprocess(path, out, ledger, 2.0, "--workers", "2", "--threads-per-worker", "1",
                               "--dashboard-address", "off")
    try:
        wait_for_runs(out / "t" / "runs", proc, complete=2, corrupt=1)  # runs in flight left half-written files
        proc.send_signal(signal.SIGINT)
        output = proc.communicate(timeout=60)[0].decode()
    finally:
        end_group(proc)
    assert proc.returncode == 130, output
    assert "interrupted" in output
    check_rerun_finishes_exactly_the_rest(path, out, ledger, monkeypatch)


def test_sigkill_of_the_client_then_rerun_finishes_only_the_missing_runs(tmp_path, monkeypatch):
    path = write_study(tmp_path, SIX)
    out, ledger = tmp_path / "results", tmp_path / "ledger.txt"
    proc = sweep_in_subprocess(path, out, ledger, 1.0, "--executor", "serial")
    try:
        wait_for_runs(out / "t" / "runs", proc, complete=2, corrupt=1)
        proc.kill()
        proc.wait(timeout=30)
    finally:
        end_group(proc)
    assert proc.returncode == -signal.SIGKILL
    check_rerun_finishes_exactly_the_rest(path, out, ledger, monkeypatch)


REAL = """
[study]
name = "real"
scene = "scenes/tiny.toml"

[grid]
numerics.alpha = [0.0, 0.1]
scene.froude = [2.5, 3.0]
"""

TINY = """
[scene]
name = "pipe_bend"
upstream_length = 0.3
downstream_length = 0.2
gauge_distance = 0.1
h0_over_D = 0.5

[fluid]
sound_speed = 35.0

[numerics]
dp = 0.02

[time]
t_end = 0.25
stop_when_steady = false
"""
SHORT_T_END = 0.1


@pytest.mark.xdist_group("dask_real_study")  # long, and shares no module fixture: a unit of its own (tests/conftest.py)
def test_four_real_sph_runs_complete_on_a_local_cluster(tmp_path):
    # The machinery tests above use a fake run; this one runs the real solver on the workers
    # (tiny coarse runs, a few seconds each), so that a study really computes on dask end to end.
    # 0.1 s, not the kill test's 0.25 s: no worker is killed here, so a run need not last long,
    # and 0.1 s is still some 600 steps.
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "tiny.toml").write_text(TINY.replace("t_end = 0.25", f"t_end = {SHORT_T_END}"))
    (tmp_path / "real.toml").write_text(REAL)
    study = load_study(tmp_path / "real.toml")
    executor = DaskExecutor(workers=2, threads_per_worker=1, dashboard_address=None)
    try:
        result = sweep(study, tmp_path / "results", executor=executor, progress=quiet())
    finally:
        executor.close()
    assert result.exit_code == 0
    assert sorted(o.state for o in result.outcomes.values()) == ["complete"] * 4
    import xarray as xr

    from sphflow.io.runfile import read_run_file

    for spec in study.runs:
        ds = read_run_file(tmp_path / "results" / "real" / "runs" / f"{spec.run_id}.nc")
        assert ds.attrs["run_id"] == spec.run_id and int(ds.attrs["steps"]) > 100
        assert float(ds["time"][-1]) == pytest.approx(SHORT_T_END, abs=0.011)
    with xr.open_dataset(tmp_path / "results" / "real" / "study.nc") as agg:
        assert agg.sizes["run"] == 4


@pytest.mark.xdist_group("dask_real_kill")  # long, and shares no module fixture: a unit of its own (tests/conftest.py)
def test_a_worker_killed_in_a_real_sph_run_does_not_lose_the_run(tmp_path):
    # As the fake-run test above, with the real solver: one worker process is killed while the
    # scheduler has a run on it, and the sweep still completes every run with a valid file.
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "tiny.toml").write_text(TINY)
    (tmp_path / "real.toml").write_text(REAL.replace("numerics.alpha = [0.0, 0.1]\n", ""))
    study = load_study(tmp_path / "real.toml")
    executor = DaskExecutor(workers=2, threads_per_worker=1, dashboard_address=None)
    killed: list[str] = []

    def kill_a_busy_worker():
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            busy = [addr for addr, keys in executor.client.processing().items() if keys]
            if busy:
                time.sleep(2.0)  # well inside the run (about 10 s), past its start-up
                pid = executor.client.run(os.getpid, workers=[busy[0]])[busy[0]]
                os.kill(pid, signal.SIGKILL)
                killed.append(busy[0])
                return
            time.sleep(0.1)

    killer = threading.Thread(target=kill_a_busy_worker)
    try:
        killer.start()
        result = sweep(study, tmp_path / "results", executor=executor, progress=quiet())
        killer.join()
    finally:
        executor.close()
    assert killed, "no run started within 120 s"
    assert result.exit_code == 0, [o.message for o in result.failed]
    for spec in study.runs:
        assert run_file_status(tmp_path / "results" / "real" / "runs" / f"{spec.run_id}.nc")[0] == "complete"


def test_a_cluster_without_a_dashboard_leaves_port_8787_alone():
    # The scheduler serves health and metrics routes even without a dashboard; on 8787 by
    # default, so a second sweep beside a first (the suite's two workers) warned that the port
    # was taken. Without a dashboard they go to a free port.
    import socket
    import warnings

    holder = socket.socket()
    try:
        holder.bind(("127.0.0.1", 8787))
        holder.listen()
    except OSError:
        holder.close()
        pytest.skip("port 8787 is taken by another process; the test needs it to itself")
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            executor = DaskExecutor(workers=1, threads_per_worker=1, dashboard_address=None)
            executor.close()
    finally:
        holder.close()
    assert not [w for w in caught if "8787" in str(w.message)]
