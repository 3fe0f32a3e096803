"""Run a study on a SLURM cluster through dask-jobqueue (an example to adapt, not a fixed tool).

Each SLURM job is one dask worker with all the job's cores: the worker offers the resource
``run=1``, so it executes one run at a time and numba uses every core of the job. The client
(this script) only submits runs and tracks their status; the workers write run files
themselves, so ``--out`` must be on a file system that the compute nodes share with the node
running this script. Stopping the script and starting it again resumes the study: complete
runs are skipped (see sphflow.study.resume).

    python pipelines/slurm_example.py studies/sensitivity_dp.toml \\
        --jobs 4 --cores 32 --memory 64GB --walltime 12:00:00 --queue compute --account myproject

One run per GPU. For a study whose runs use numerics.backend = "cuda" (e.g. ``[numerics]
backend = "cuda"`` in the study file), each job also asks for one GPU (``#SBATCH
--gres=gpu:1``, or ``--gres=gpu:TYPE:1`` with ``--gpu-type TYPE``); SLURM sets the job's
CUDA_VISIBLE_DEVICES to that GPU, so the job's one worker runs its one run at a time on it, and
``--jobs`` is the number of GPUs the study runs on at once. A run on the GPU needs few CPU
cores (the host only drives the steps and samples the probes), so ask for a few; e.g. with
studies/onset_map_gpu.toml a copy of studies/onset_map.toml with ``[numerics] backend = "cuda"``:

    python pipelines/slurm_example.py studies/onset_map_gpu.toml \\
        --jobs 8 --cores 4 --memory 16GB --walltime 04:00:00 --queue gpu --account myproject

dask-jobqueue is not a core dependency of sphflow; install it where this script runs
(``pip install -e '.[slurm]'`` or ``pip install dask-jobqueue``). tests/test_slurm_example.py
runs this script end to end with stand-ins for sbatch and scancel (tests/test_gpu_sweep.py checks
the GPU job script). Equivalent without this script: start a scheduler and workers by hand
(``dask worker ADDRESS --nthreads 32 --resources run=1``; one per GPU pinned to it with
``CUDA_VISIBLE_DEVICES=0 dask worker ADDRESS --nthreads 4 --resources run=1``, ``=1`` ...) and run
``sphflow sweep STUDY.toml --scheduler ADDRESS``. On one machine with GPUs, ``sphflow sweep``
itself starts one worker per GPU, each pinned to its device (docs/performance.md).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("study", help="study file, e.g. studies/sensitivity_dp.toml")
    p.add_argument("--out", default="results", help="results folder on a shared file system (default: results)")
    p.add_argument("--jobs", type=int, default=2, help="SLURM jobs, i.e. dask workers (default 2)")
    p.add_argument("--cores", type=int, default=16, help="cores per job; numba threads of a run (default 16)")
    p.add_argument("--memory", default="32GB", help="memory per job (default 32GB)")
    p.add_argument("--walltime", default="08:00:00", help="wall-clock limit per job (default 08:00:00)")
    p.add_argument("--queue", help="SLURM partition")
    p.add_argument("--account", help="SLURM account")
    p.add_argument("--gpu-type", metavar="TYPE",
                   help="studies on numerics.backend = 'cuda': the GPU type each job asks for "
                        "(#SBATCH --gres=gpu:TYPE:1; default: any, --gres=gpu:1)")
    p.add_argument("--match", action="append", help="only runs whose case label matches this glob (repeatable)")
    p.add_argument("--retry-failed", action="store_true", help="re-run complete runs classified unstable")
    return p.parse_args(argv)


def gres(study, gpu_type: str | None) -> str | None:
    """The job's GPU request: one GPU for a study on the CUDA backend, none otherwise."""
    from sphflow.study.cli import study_backends

    if "cuda" not in study_backends(study):
        if gpu_type:
            raise ValueError(f"--gpu-type = {gpu_type!r} asks for a GPU per job, but the runs of study {study.name} "
                             f"use numerics.backend = 'cpu': allowed only for a study on numerics.backend = 'cuda'")
        return None
    if gpu_type is not None and not re.fullmatch(r"[A-Za-z0-9_.-]+", gpu_type):
        raise ValueError(f"--gpu-type = {gpu_type!r} is out of range: allowed a SLURM GPU type name (letters, "
                         f"digits, '_', '.', '-'), e.g. a100")
    return f"gpu:{gpu_type}:1" if gpu_type else "gpu:1"


def make_cluster(args, gpu: str | None = None):
    """A SLURMCluster whose workers each run one sphflow run at a time on all their cores, and
    with ``gpu`` (a --gres value, :func:`gres`) on the job's one GPU."""
    try:
        from dask_jobqueue import SLURMCluster
    except ImportError:
        sys.exit("pipelines/slurm_example.py needs dask-jobqueue, which sphflow does not install: "
                 "pip install dask-jobqueue")
    cluster = SLURMCluster(
        queue=args.queue,
        account=args.account,
        cores=args.cores,
        processes=1,                      # one worker process per job ...
        memory=args.memory,
        walltime=args.walltime,
        worker_extra_args=["--resources", "run=1"],       # ... that admits one run at a time
        job_script_prologue=[f"export NUMBA_NUM_THREADS={args.cores}", "export OMP_NUM_THREADS=1"],
        # one GPU per job: SLURM points the job's CUDA_VISIBLE_DEVICES at it
        job_extra_directives=[f"--gres={gpu}"] if gpu else [],
    )
    cluster.scale(jobs=args.jobs)
    return cluster


def main(argv=None) -> int:
    args = parse_args(argv)
    from distributed import Client

    from sphflow.study import DaskExecutor, load_study, sweep
    from sphflow.study.sweep import summary_lines

    try:
        study = load_study(Path(args.study))  # a bad study file stops here, before any job is queued
        gpu = gres(study, args.gpu_type)
    except ValueError as err:
        print(f"slurm_example: error: {err}", file=sys.stderr)
        return 2
    cluster = make_cluster(args, gpu)
    client = Client(cluster)
    try:
        per_job = f", one GPU each (--gres={gpu})" if gpu else ""
        print(f"{study.name}: {study.title}; SLURM jobs requested: {args.jobs}{per_job}; "
              f"dashboard {client.dashboard_link}")
        executor = DaskExecutor(client=client, retries=study.retries, one_run_per_worker=True)
        result = sweep(study, args.out, executor=executor, match=args.match, retry_failed=args.retry_failed)
    finally:
        client.close()
        cluster.close()
    for line in summary_lines(result):
        print(line)
    return result.exit_code


if __name__ == "__main__":
    sys.exit(main())
