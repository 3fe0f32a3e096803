"""One run per GPU (issue 22, item 5): a sweep of a study on numerics.backend = "cuda" pins one
local dask worker to each visible GPU, and refuses more workers than GPUs.

No GPU here, so the devices are stand-ins: CUDA_VISIBLE_DEVICES lists made-up entries (the
sweep takes them as the visible GPUs, as it takes a batch scheduler's allocation), numba runs
its CUDA simulator where the backend check needs a device, and the runs are the fake run of
tests/test_study_fakes.py, which records what CUDA_VISIBLE_DEVICES its worker process sees.
What this cannot show is CUDA itself honouring the variable (it does: it is CUDA's own
device mask, read when the driver initialises, which in a worker is after the nanny set it).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from sphflow.study.executors import DaskExecutor, gpu_worker_devices, visible_gpus
from test_study_fakes import fake_run
from test_study_spec import HEAD, write_study

TESTS = Path(__file__).resolve().parent

CUDA_STUDY = HEAD + """
[numerics]
backend = "cuda"

[grid]
numerics.alpha = [0.0, 0.01, 0.1]
"""


def pinned_run(config, run_path, log_path, **kwargs) -> str:
    """fake_run, after writing which GPU entries this worker process sees to $SPHFLOW_GPU_LEDGER."""
    with open(os.environ["SPHFLOW_GPU_LEDGER"], "a") as ledger:
        ledger.write(f"{Path(run_path).stem} {os.getpid()} {os.environ.get('CUDA_VISIBLE_DEVICES', '-')} "
                     f"{config.numerics.backend}\n")
    return fake_run(config, run_path, log_path, **kwargs)


def test_each_worker_gets_one_gpu_and_never_more_workers_than_gpus():
    assert gpu_worker_devices(None, ["0", "1", "2", "3"]) == ("0", "1", "2", "3")
    assert gpu_worker_devices(2, ["0", "1", "2", "3"]) == ("0", "1")
    assert gpu_worker_devices(1, ("GPU-8f3a", "GPU-77c1")) == ("GPU-8f3a",)
    assert gpu_worker_devices(None, [5, 7]) == ("5", "7")
    with pytest.raises(ValueError, match=r"--workers = 3 is out of range for a study on the CUDA backend: "
                                         r"allowed an integer in 1\.\.2 \(one run per GPU; this machine shows 2: "
                                         r"CUDA_VISIBLE_DEVICES 0,1\)"):
        gpu_worker_devices(3, ["0", "1"])
    for bad in (0, -1, True, 1.5):
        with pytest.raises(ValueError, match=rf"--workers = {bad!r} is out of range"):
            gpu_worker_devices(bad, ["0", "1"])
    with pytest.raises(ValueError, match="numerics.backend = 'cuda': this machine shows no GPU"):
        gpu_worker_devices(None, [])


def test_visible_gpus_reads_cuda_visible_devices(monkeypatch):
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "2, 0,GPU-5d7e-11aa")
    assert visible_gpus() == ("2", "0", "GPU-5d7e-11aa")
    monkeypatch.setenv("CUDA_VISIBLE_DEVICES", "1,bogus,3")  # CUDA ignores the entries from an invalid one on
    assert visible_gpus() == ("1",)
    for hidden in ("", "-1"):
        monkeypatch.setenv("CUDA_VISIBLE_DEVICES", hidden)
        assert visible_gpus() == ()


def test_the_local_cluster_pins_each_worker_process_to_its_own_device():
    """Two worker processes, given stand-in devices: each sees exactly one, a different one."""
    with DaskExecutor(gpus=["3", "GPU-5d7e"], threads_per_worker=1, dashboard_address=None) as executor:
        seen = executor.client.run(lambda: (os.environ.get("CUDA_VISIBLE_DEVICES"), os.getpid()))
        assert sorted(device for device, _ in seen.values()) == ["3", "GPU-5d7e"]
        assert len({pid for _, pid in seen.values()}) == 2 and os.getpid() not in {pid for _, pid in seen.values()}
        assert executor.slots == 2 and executor.one_run_per_worker
        assert "one GPU per worker (CUDA_VISIBLE_DEVICES 3, GPU-5d7e)" in executor.describe()
    with pytest.raises(ValueError, match="a cluster started elsewhere pins its own"):
        DaskExecutor(scheduler="tcp://127.0.0.1:1", gpus=["0"])


def sweep(tmp_path, devices: str, *options: str) -> subprocess.CompletedProcess:
    study = write_study(tmp_path, CUDA_STUDY)
    env = dict(os.environ, CUDA_VISIBLE_DEVICES=devices, NUMBA_ENABLE_CUDASIM="1",
               SPHFLOW_GPU_LEDGER=str(tmp_path / "ledger.txt"), SPHFLOW_FAKE_SLEEP="1.0",
               PYTHONPATH=os.pathsep.join([str(TESTS), os.environ.get("PYTHONPATH", "")]))
    command = [sys.executable, "-m", "sphflow", "sweep", str(study), "--out", str(tmp_path / "results"),
               "--dashboard-address", "off", "--run-function", "test_gpu_sweep:pinned_run", *options]
    return subprocess.run(command, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=240)


def test_sphflow_sweep_of_a_cuda_study_runs_one_run_per_gpu(tmp_path):
    """``sphflow sweep`` of a three-run CUDA study on a machine showing two GPUs: two workers, one
    per GPU, every run on a worker that sees one device, both devices used."""
    done = sweep(tmp_path, "4,6")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "2 worker(s)" in done.stdout and "one GPU per worker (CUDA_VISIBLE_DEVICES 4, 6)" in done.stdout
    rows = [line.split() for line in (tmp_path / "ledger.txt").read_text().splitlines()]
    assert len(rows) == 3 and {backend for *_, backend in rows} == {"cuda"}
    device_of = {}
    for _, pid, device, _ in rows:
        assert device_of.setdefault(pid, device) == device  # a worker keeps its device
    assert sorted(device_of.values()) == ["4", "6"]  # two workers, one per GPU, both ran runs


def test_sphflow_sweep_refuses_more_workers_than_gpus_before_starting_anything(tmp_path):
    done = sweep(tmp_path, "4,6", "--workers", "3")
    assert done.returncode == 2, done.stdout + done.stderr
    assert "--workers = 3 is out of range for a study on the CUDA backend: allowed an integer in 1..2" in done.stderr
    assert not (tmp_path / "ledger.txt").exists() and not (tmp_path / "results" / "t" / "runs").exists()


def slurm_example():
    from pipeline_scripts import load_pipeline_script

    return load_pipeline_script("slurm_example")


def test_the_slurm_example_asks_one_gpu_per_job_for_a_cuda_study(tmp_path):
    """pipelines/slurm_example.py: a job of a CUDA study asks for one GPU (--gres=gpu:1, or a type)
    and is still one worker running one run at a time; a CPU study's job asks for none, and a GPU
    type for it is refused. (tests/test_slurm_example.py runs the example end to end on a CPU study.)"""
    pytest.importorskip("dask_jobqueue")
    from sphflow.study import load_study

    example = slurm_example()
    cuda_study = load_study(write_study(tmp_path, CUDA_STUDY, "gpu.toml"))
    cpu_study = load_study(write_study(tmp_path, HEAD + "[grid]\nnumerics.alpha = [0.0]\n", "cpu.toml"))
    assert example.gres(cuda_study, None) == "gpu:1"
    assert example.gres(cuda_study, "a100") == "gpu:a100:1"
    assert example.gres(cpu_study, None) is None
    with pytest.raises(ValueError, match=r"--gpu-type = 'a100' asks for a GPU per job, but the runs of study t use "
                                         r"numerics.backend = 'cpu'"):
        example.gres(cpu_study, "a100")
    with pytest.raises(ValueError, match=r"--gpu-type = 'a100:2' is out of range"):
        example.gres(cuda_study, "a100:2")
    args = example.parse_args([str(tmp_path / "gpu.toml"), "--jobs", "0", "--cores", "4", "--queue", "gpu"])
    for gpu, expected, absent in (("gpu:1", "#SBATCH --gres=gpu:1", None), (None, "#SBATCH -p gpu", "--gres")):
        cluster = example.make_cluster(args, gpu)
        try:
            script = cluster.job_script()
        finally:
            cluster.close()
        for line in (expected, "#SBATCH --cpus-per-task=4", "export NUMBA_NUM_THREADS=4", "--resources run=1",
                     "--nthreads 4"):
            assert line in script, script
        assert absent is None or absent not in script
