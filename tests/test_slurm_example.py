"""pipelines/slurm_example.py end to end, with stand-ins for SLURM's commands.

There is no batch queue here, so ``sbatch`` is a script that runs the job script dask-jobqueue
writes as a local background process (in its own session, which ``scancel`` ends), and
``squeue`` answers nothing. Everything else is real: the example builds its SLURMCluster, the
job script starts a dask worker with the example's settings, the worker connects to the
example's scheduler and computes a two-run study of tiny coarse pipe bends with the real
solver, and the files land where the example was told. What this cannot check is SLURM itself
(queueing, the #SBATCH lines' effect on a real scheduler).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("dask_jobqueue")

from sphflow.io.runfile import run_file_status  # noqa: E402
from sphflow.study import load_study  # noqa: E402
from test_study_dask import REAL, TINY  # noqa: E402

REPO = Path(__file__).resolve().parent.parent

SBATCH = """#!/bin/bash
# stand-in for sbatch: run a copy of the job script here, in a session of its own
script="${@: -1}"
id=$(( $(ls "$JOBS" | wc -l) + 1000 ))
cp "$script" "$JOBS/job-$id.sh"
setsid bash "$JOBS/job-$id.sh" > "$JOBS/job-$id.out" 2>&1 < /dev/null &
echo $! > "$JOBS/job-$id.pid"
echo "Submitted batch job $id"
"""
SCANCEL = """#!/bin/bash
for id in "$@"; do
  [ -f "$JOBS/job-$id.pid" ] && kill -- -"$(cat "$JOBS/job-$id.pid")" 2>/dev/null
done
exit 0
"""
SQUEUE = "#!/bin/bash\nexit 0\n"

STUDY = REAL.replace('name = "real"', 'name = "slurm"').replace("numerics.alpha = [0.0, 0.1]\n", "")


def test_the_slurm_example_runs_a_study_through_dask_jobqueue(tmp_path):
    bin_dir, jobs = tmp_path / "bin", tmp_path / "jobs"
    bin_dir.mkdir()
    jobs.mkdir()
    for name, text in (("sbatch", SBATCH), ("scancel", SCANCEL), ("squeue", SQUEUE)):
        (bin_dir / name).write_text(text)
        (bin_dir / name).chmod(0o755)
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "tiny.toml").write_text(TINY)
    (tmp_path / "slurm.toml").write_text(STUDY)
    env = dict(os.environ, PATH=f"{bin_dir}{os.pathsep}{os.environ['PATH']}", JOBS=str(jobs))
    command = [sys.executable, str(REPO / "pipelines" / "slurm_example.py"), str(tmp_path / "slurm.toml"),
               "--out", str(tmp_path / "results"), "--jobs", "1", "--cores", "2", "--memory", "4GB",
               "--walltime", "00:10:00", "--queue", "compute", "--account", "myproject"]
    try:
        done = subprocess.run(command, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    finally:
        for pid_file in jobs.glob("job-*.pid"):  # whatever the example's close left running
            try:
                os.killpg(int(pid_file.read_text()), signal.SIGKILL)
            except (ProcessLookupError, ValueError):
                pass
    assert done.returncode == 0, done.stdout + done.stderr
    assert "2 run(s): 2 computed" in done.stdout
    study = load_study(tmp_path / "slurm.toml")
    for spec in study.runs:
        assert run_file_status(tmp_path / "results" / "slurm" / "runs" / f"{spec.run_id}.nc")[0] == "complete"
    scripts = list(jobs.glob("job-*.sh"))
    assert len(scripts) == 1  # one SLURM job: one worker
    script = scripts[0].read_text()
    for expected in ("#SBATCH -p compute", "#SBATCH -A myproject", "#SBATCH --cpus-per-task=2", "#SBATCH -t 00:10:00",
                     "export NUMBA_NUM_THREADS=2", "--resources run=1", "--nthreads 2"):
        assert expected in script, script
