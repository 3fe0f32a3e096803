"""``sphflow sweep STUDY.toml``: run a study from the command line.

The lead's ``sphflow/cli.py`` wires :func:`add_subcommand` into the ``sphflow`` parser;
``python -m sphflow.study sweep STUDY.toml`` works on its own too. Exit status: 0 when every
run is complete, 1 when a run failed for infrastructure reasons (its log says why), 2 for a
bad study file or bad options, or runs too large for this machine's memory (nothing was
computed), 4 when runs were left to another process that is computing them (their lock files
are held; rerun once it is done), 130 after Ctrl-C (complete runs are kept; the same command
finishes the rest).
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

DESCRIPTION = """Run every run of a study that is not complete yet, drive its onset searches, and
aggregate the results into OUT/<study>/study.nc. Runs are content-addressed
(OUT/<study>/runs/<run_id>.nc): complete ones are skipped, missing or corrupt ones are run,
and nothing complete is overwritten without --force."""


def add_subcommand(subparsers) -> argparse.ArgumentParser:
    """Add ``sweep`` to an argparse subparsers object (``parser.add_subparsers()``)."""
    p = subparsers.add_parser("sweep", help="run a study's missing runs and aggregate them into study.nc",
                              description=DESCRIPTION)
    p.add_argument("study", help="study file, e.g. studies/quick.toml")
    p.add_argument("--match", action="append", metavar="GLOB",
                   help="only runs whose case label matches (repeatable), e.g. 'grid/h0_over_D=0.6*' or 'onset/*'")
    add_execution_options(p)
    p.set_defaults(func=run_sweep_command)
    return p


def add_execution_options(p: argparse.ArgumentParser) -> None:
    """The options of where and how a study's runs execute; ``sphflow pipeline`` shares them."""
    p.add_argument("--executor", choices=("serial", "dask"), default="dask",
                   help="where runs execute: dask (default; a local cluster of processes unless --scheduler) "
                        "or serial (this process, one run at a time)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="connect to an existing dask scheduler (e.g. tcp://10.0.0.5:8786) instead of starting one")
    p.add_argument("--workers", type=int, metavar="N",
                   help="local cluster: worker processes (default: cores / threads per worker; for a study on "
                        "numerics.backend = 'cuda', one per visible GPU, each pinned to its GPU, and at most that)")
    p.add_argument("--threads-per-worker", type=int, metavar="N",
                   help="local cluster: numba threads per worker (default: cores / workers, or 1)")
    p.add_argument("--dashboard-address", default="127.0.0.1:8787", metavar="ADDRESS",
                   help="local cluster: dashboard address (default 127.0.0.1:8787, this machine only; "
                        "'off' for none; needs bokeh)")
    p.add_argument("--force", action="store_true", help="re-run complete runs too (they are replaced atomically)")
    p.add_argument("--retry-failed", action="store_true",
                   help="re-run complete runs whose flow class is unstable (3)")
    p.add_argument("--dry-run", action="store_true", help="list what would run and why; compute nothing")
    p.add_argument("--out", default="results", metavar="DIR", help="results folder (default: results)")
    p.add_argument("--retries", type=int, metavar="N",
                   help="re-tries of a run after an infrastructure failure (default: the study's, 2)")
    p.add_argument("--run-function", metavar="MODULE:FUNCTION",
                   help="call this instead of sphflow.run:run_one (same signature; for tests and other solvers)")
    add_checkpoint_option(p)


def add_checkpoint_option(p: argparse.ArgumentParser) -> None:
    """``--checkpoint-every``, shared by ``sphflow run``, ``sweep`` and ``pipeline``."""
    from ..io.checkpoint import DEFAULT_EVERY_S

    p.add_argument("--checkpoint-every", type=float, default=DEFAULT_EVERY_S, metavar="SECONDS",
                   help=f"write a restart file every SECONDS of wall time (default {DEFAULT_EVERY_S:g}; 0 = never); "
                        "a run killed part-way resumes from it when run again")


def check_checkpoint_every(seconds: float) -> None:
    if not seconds >= 0.0:
        raise ValueError(f"--checkpoint-every = {seconds!r} is out of range: allowed >= 0 s (0 = never)")


#: URL schemes of dask.distributed's comms.
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx", "inproc")
#: Seconds a sweep waits for --scheduler to answer before it gives up.
SCHEDULER_TIMEOUT_S = 5
_ADDRESS = re.compile(r"^(?:(?P<scheme>[A-Za-z][A-Za-z0-9+.-]*)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+)"
                      r"(?::(?P<port>[0-9]+))?/?$")


def check_scheduler_address(address: str) -> None:
    """Refuse at once what cannot be a dask scheduler's address (before any connection)."""
    example = "expected a URL such as tcp://10.0.0.5:8786 (scheme://host:port)"
    match = _ADDRESS.match(address or "")
    if match is None or not (match["scheme"] or match["port"]):
        raise ValueError(f"--scheduler {address!r} is not a scheduler address: {example}")
    if match["scheme"] and match["scheme"].lower() not in SCHEDULER_SCHEMES:
        raise ValueError(f"--scheduler {address!r}: scheme {match['scheme']!r} is out of range: allowed "
                         f"{', '.join(SCHEDULER_SCHEMES)} ({example})")
    if match["port"] and not 1 <= int(match["port"]) <= 65535:
        raise ValueError(f"--scheduler {address!r}: port {match['port']} is out of range: allowed 1..65535")


def _check_options(args) -> None:
    from ..config import check_range

    if args.executor == "serial" and args.scheduler:
        raise ValueError("--scheduler needs --executor dask")
    if args.scheduler is not None:
        check_scheduler_address(args.scheduler)
    if args.executor == "serial" or args.scheduler:
        for name in ("workers", "threads_per_worker"):
            if getattr(args, name) is not None:
                where = "--executor serial" if args.executor == "serial" else "--scheduler"
                raise ValueError(f"--{name.replace('_', '-')} sizes the local dask cluster; it has no meaning with {where}")
    if args.retries is not None:
        check_range("--retries", args.retries, lambda v: v >= 0, ">= 0", integer=True)
    check_checkpoint_every(args.checkpoint_every)


def make_executor(args, run_function, retries: int, gpus=()):
    """The executor the options ask for (a local dask cluster starts here). ``gpus``: the
    devices the local cluster pins one worker each to (:func:`local_gpus`)."""
    from .executors import DaskExecutor, SerialExecutor

    if args.executor == "serial":
        return SerialExecutor(run_function, retries=retries, checkpoint_every=args.checkpoint_every)
    client = None
    if args.scheduler:
        client = connect_scheduler(args.scheduler)
    return DaskExecutor(client, scheduler=args.scheduler, workers=None if gpus else args.workers,
                        threads_per_worker=args.threads_per_worker, dashboard_address=args.dashboard_address,
                        retries=retries, run_function=run_function, checkpoint_every=args.checkpoint_every,
                        own_client=client is not None, gpus=gpus)


def study_backends(study) -> set[str]:
    """The numerics.backend values of a study's runs (and of its onset probes' base)."""
    backends = {spec.config.numerics.backend for spec in study.runs}
    if study.onset is not None:
        backends.add(study.base.numerics.backend)
    return backends


def local_gpus(args, study, devices=None) -> tuple[str, ...]:
    """The GPUs a local run of a study on the CUDA backend uses, before anything starts.

    For a study with runs on numerics.backend = "cuda" executed here (not --scheduler): a
    ConfigError naming the backend and its install where this machine cannot run it, and for
    the local dask cluster one device per worker (executors.gpu_worker_devices: all visible
    GPUs, or --workers of them; more workers than GPUs is refused). ``devices`` defaults to
    executors.visible_gpus(). () for CPU studies, the serial executor and --scheduler.
    """
    from ..config import check_backend
    from .executors import gpu_worker_devices, visible_gpus

    if args.scheduler or "cuda" not in study_backends(study):
        return ()
    cuda = next(spec.config for spec in study.runs if spec.config.numerics.backend == "cuda") \
        if any(spec.config.numerics.backend == "cuda" for spec in study.runs) else study.base
    check_backend(cuda.numerics)
    if args.executor != "dask":
        return ()
    return gpu_worker_devices(args.workers, visible_gpus() if devices is None else devices)


def connect_scheduler(address: str, timeout: float = SCHEDULER_TIMEOUT_S):
    """A distributed.Client of the scheduler at ``address``, or a ValueError naming it after
    ``timeout`` s (dask's own default waits 30 s and ends in a long OSError traceback)."""
    import logging

    from distributed import Client

    quiet = logging.getLogger("distributed")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)  # the failed connection's retries are not news: the error below is
    try:
        return Client(address, timeout=timeout)
    except Exception as err:  # OSError (timed out, refused) and whatever a non-scheduler answers with
        detail = str(err).splitlines()[0][:200] if str(err) else ""
        raise ValueError(f"--scheduler {address}: no dask scheduler answered there within {timeout:g} s "
                         f"({type(err).__name__}{': ' + detail if detail else ''}); check the address and that "
                         f"the scheduler is running (dask scheduler --port PORT)") from None
    finally:
        quiet.setLevel(level)


def check_execution_options(args) -> None:
    """Raise ValueError for options that contradict each other or are out of range."""
    from .executors import local_cluster_shape

    _check_options(args)
    if args.executor == "dask" and not args.scheduler:
        local_cluster_shape(args.workers, args.threads_per_worker)  # range errors before anything starts


def run_sweep_command(args, study=None, planned: dict | None = None) -> int:
    """``sphflow sweep``; ``study`` is the loaded study when the caller has read it already.

    A dry run adds the estimated cost of each run it would compute to ``planned`` (run_id ->
    cost.RunCost), so that a pipeline can total its studies counting a shared run once.
    """
    from ..outdir import check_out_dir
    from .executors import load_run_function
    from .progress import Progress
    from .spec import load_study
    from .sweep import plan_lines, summary_lines, sweep

    check_execution_options(args)
    check_out_dir(args.out, create=False)
    study = study if study is not None else load_study(Path(args.study))
    check_match(study, args.match)
    run_function = load_run_function(args.run_function) if args.run_function else None
    retries = study.retries if args.retries is None else args.retries
    common = dict(out=args.out, match=args.match, force=args.force, retry_failed=args.retry_failed)
    # What would run, decided from the files on disk (computes and writes nothing), and
    # whether each of those runs fits in this machine's memory: before anything is built.
    plan = sweep(study, dry_run=True, progress=Progress(study.name, stream=_Null()), **common)
    to_run = {rid: spec for rid, (spec, decision) in plan.decisions.items() if decision.action == "run"}
    refusals = {} if args.scheduler else _memory_refusals(study, to_run)
    if args.dry_run:
        from .cost import cost_line, estimate_run, measured_speed

        costs = {rid: estimate_run(spec.config) for rid, spec in to_run.items() if rid not in refusals}
        print(f"{study.name}: {study.title} ({study.path})")
        for line in plan_lines(plan, costs, {rid: "does not fit in this machine's memory" for rid in refusals}):
            print(line)
        print(f"{study.name}: {cost_line(list(costs.values()), measured_speed(Path(args.out)), Path(args.out))}")
        if plan.onset:
            print(f"{study.name}: plus the onset searches' probes, each about the cost of a run at its h0/D")
        if planned is not None:
            planned.update(costs)
        if refusals:
            raise ValueError(_refusal_text(refusals))
        return 0
    if refusals:
        raise ValueError(_refusal_text(refusals))
    gpus = local_gpus(args, study) if to_run or plan.onset else ()
    check_out_dir(args.out)
    try:
        with make_executor(args, run_function, retries, gpus) as executor:
            print(f"{study.name}: {study.title}; {executor.describe()}", flush=True)
            result = sweep(study, executor=executor, **common)
    except KeyboardInterrupt:
        print(f"{study.name}: interrupted; rerun the same command to finish", file=sys.stderr)
        return 130
    for line in summary_lines(result):
        print(line)
    return result.exit_code


def check_match(study, patterns: list[str] | None) -> None:
    """``--match`` that selects nothing is an error that lists what it could have matched."""
    from .spec import select_runs

    if not patterns:
        return
    if select_runs(study.runs, patterns):
        return
    if study.onset is not None:
        import fnmatch

        names = [f"{study.onset.name}/h0_over_D={eta:g}" for eta in study.onset.h0_over_D]
        if any(fnmatch.fnmatchcase(n, p) for n in names for p in patterns):
            return
    else:
        names = []
    labels = [spec.label for spec in study.runs] + names
    shown = ", ".join(labels[:40]) + (f", ... ({len(labels) - 40} more)" if len(labels) > 40 else "")
    raise ValueError(f"--match {' '.join(patterns)} matches no run of study {study.name} ({study.path}); "
                     f"its run labels: {shown}")


def _memory_refusals(study, runs: dict) -> dict:
    """run_id -> the refusal of each run that would not fit in this machine's memory."""
    from ..memory import MemoryRefusal, available_memory, check_memory

    available = available_memory()
    refusals = {}
    for rid, spec in runs.items():
        try:
            check_memory(spec.config, f"{study.path}: case {spec.label!r}", available)
        except MemoryRefusal as err:
            refusals[rid] = err
    return refusals


def _refusal_text(refusals: dict) -> str:
    first, *others = refusals.values()
    text = str(first)
    if others:
        text += f"; {len(others)} other run(s) of the study do not fit either"
    return text + "; nothing was computed"


class _Null:
    """A stream that swallows the progress line of a dry run."""

    def write(self, text: str) -> int:
        return len(text)

    def flush(self) -> None:
        pass

    def isatty(self) -> bool:
        return False


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m sphflow.study", description=__doc__.splitlines()[0])
    add_subcommand(parser.add_subparsers(dest="command", required=True))
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as err:  # StudyError and option errors: a clear message, no traceback
        print(f"sphflow: error: {err}", file=sys.stderr)
        return 2


__all__ = ["add_subcommand", "add_execution_options", "add_checkpoint_option", "check_checkpoint_every",
           "check_execution_options", "run_sweep_command", "make_executor", "study_backends", "local_gpus",
           "build_parser", "main"]
