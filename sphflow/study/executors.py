"""Where runs execute: in this process (serial) or on a dask.distributed cluster.

Both executors take :class:`RunTask` objects and give back :class:`RunOutcome` objects as the
runs finish, so the sweep neither knows nor cares where a run happened. The work itself is
:func:`execute_run`, the same function in both: it calls the run function (by default
``sphflow.run.run_one``, imported lazily on the worker), which writes the run file
atomically, and then checks that file. Workers write their own files; the client only tracks
outcomes. While the run function runs, :func:`execute_run` holds the run's lock file
(sphflow.study.lock), so that two sweeps of one results folder never compute the same run: a
run whose lock another live process holds comes back "elsewhere" without being run, and a run
that the machine's memory cannot hold (sphflow.memory) comes back failed without being tried.

Failure has two meanings. A run that is physically unstable still writes a complete run file
(flow class 3) and returns normally: that is a result and is never retried. An exception, or
a worker process that dies, is an infrastructure failure: dask re-runs the task on another
worker (``retries=`` for exceptions, the scheduler's ``allowed-failures`` for dead workers),
and the serial executor retries exceptions the same number of times.

One run at a time per dask worker: numba's thread pool is shared by the process, so two runs
in one worker would fight over it. The local cluster gives each worker the resource
``run=1`` and every task asks for it; a run then uses the worker's threads through numba.

One run per GPU: for a study whose runs use numerics.backend = "cuda", the local cluster has
one worker per visible GPU (or ``--workers`` of them, at most one per GPU), and each worker's
process sees only its own device: CUDA_VISIBLE_DEVICES is set to one entry in the environment
its nanny starts it with (:class:`PinnedGPUCluster`), so CUDA is initialised there already
pinned, the run's device 0 is that GPU, and a worker the nanny restarts after a crash keeps it.
(numba.cuda.select_device in a worker plugin would come too late: importing the CUDA backend
creates a context on device 0, and every worker would then hold one on the first GPU.)
"""

from __future__ import annotations

import importlib
import logging
import inspect
import os
import re
import socket
import sys
import time
import traceback
import uuid
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ..config import RunConfig, check_range
from ..io.runfile import run_file_status
from .lock import RunLock, RunLockHeld
from .resume import ELSEWHERE, read_flow_class

#: Worker resource that admits one run per worker (see the module docstring).
RUN_RESOURCE = "run"


@dataclass(frozen=True)
class RunTask:
    """Everything a worker needs for one run; small and picklable."""

    run_id: str
    label: str
    config: RunConfig
    run_path: str
    log_path: str
    allow_unsafe: tuple[str, ...] = ()
    overwrite: bool = False
    threads: int | None = None
    """numba threads for this run; None = the worker's threads (1 if it runs several tasks at once)."""


@dataclass(frozen=True)
class RunOutcome:
    """How a run ended: "complete" (a run file exists), "skipped" (it already did), "failed", or
    "elsewhere" (another process holds its lock and is computing it; see sphflow.study.lock)."""

    run_id: str
    label: str
    state: str
    flow_class: int | None = None
    seconds: float = 0.0
    message: str = ""


class RunFileError(RuntimeError):
    """The run function returned but left no complete run file: an infrastructure failure."""


# --------------------------------------------------------------------------- the work


def default_run_function() -> Callable:
    """``sphflow.run.run_one``, imported only where a run executes."""
    from ..run import run_one

    return run_one


def load_run_function(spec: str) -> Callable:
    """``"package.module:function"`` -> the function (for tests and alternative run functions)."""
    module, sep, name = spec.partition(":")
    if not sep or not module or not name:
        raise ValueError(f"--run-function {spec!r}: expected MODULE:FUNCTION, e.g. sphflow.run:run_one")
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError) as err:
        raise ValueError(f"--run-function {spec!r} cannot be loaded: {err}") from None


def accepts_keyword(function: Callable, name: str) -> bool:
    """Whether a run function takes the keyword ``name`` (or any keyword)."""
    try:
        params = inspect.signature(function).parameters
    except (TypeError, ValueError):
        return False
    return name in params or any(p.kind is p.VAR_KEYWORD for p in params.values())


def execute_run(task: RunTask, run_function: Callable | None = None,
                checkpoint_every: float | None = None) -> RunOutcome:
    """Run one task where it stands (this process or a dask worker) and check its run file.

    Raises on infrastructure failure, after writing the traceback to the run's log, so that
    the executor can retry it; the retry resumes from the run's last checkpoint (see
    sphflow.io.checkpoint). ``checkpoint_every`` [s of wall time] is passed on to run
    functions that take it; None leaves the run function's default.
    """
    start = time.perf_counter()
    run_path, log_path = Path(task.run_path), Path(task.log_path)
    if not task.overwrite and run_file_status(run_path)[0] == "complete":
        # Finished meanwhile (another client, a worker that outlived its client): keep it.
        return RunOutcome(task.run_id, task.label, "skipped", read_flow_class(run_path), 0.0, "already complete")
    refusal = _memory_refusal(task)
    if refusal:  # a result of this machine, not an accident: not retried
        return RunOutcome(task.run_id, task.label, "failed", None, 0.0, refusal)
    run_path.parent.mkdir(parents=True, exist_ok=True)
    log_path.parent.mkdir(parents=True, exist_ok=True)
    lock = RunLock(run_path, log_path)
    try:
        lock.acquire()
    except RunLockHeld as held:
        return RunOutcome(task.run_id, task.label, ELSEWHERE, None, 0.0, str(held))
    try:
        if not task.overwrite and run_file_status(run_path)[0] == "complete":
            # Another process finished it between the check above and the lock: keep it.
            return RunOutcome(task.run_id, task.label, "skipped", read_flow_class(run_path), 0.0, "already complete")
        _limit_threads(task.threads if task.threads else _worker_threads())
        function = run_function or default_run_function()
        kwargs = {"allow_unsafe": task.allow_unsafe} if task.allow_unsafe else {}
        if checkpoint_every is not None and accepts_keyword(function, "checkpoint_every"):
            kwargs["checkpoint_every"] = checkpoint_every
        try:
            function(task.config, run_path, log_path, **kwargs)
            state, why = run_file_status(run_path)
            if state != "complete":
                raise RunFileError(f"the run function returned but the run file is {state}: {why}")
        except Exception as err:
            _append_traceback(log_path, task, err)
            raise
    finally:
        lock.release()
    return RunOutcome(task.run_id, task.label, "complete", read_flow_class(run_path), time.perf_counter() - start)


def _memory_refusal(task: RunTask) -> str:
    """Why this machine cannot hold the run ("" when it can, or when that cannot be told)."""
    from ..memory import MemoryRefusal, check_memory

    try:
        check_memory(task.config, f"run {task.label} ({task.run_id}) on host {socket.gethostname()}")
    except MemoryRefusal as err:
        return str(err)
    except ValueError:  # a scene without an estimate: the run function decides
        return ""
    return ""


def _worker_threads() -> int | None:
    """Threads a run may use on this dask worker: all of them if it admits one run at a time."""
    if "distributed" not in sys.modules:  # not on a dask worker; the serial executor leaves numba alone
        return None
    from distributed import get_worker

    try:
        worker = get_worker()
    except ValueError:
        return None
    one_at_a_time = worker.state.total_resources.get(RUN_RESOURCE) == 1
    return worker.state.nthreads if one_at_a_time else 1


def _limit_threads(threads: int | None) -> None:
    """Give numba ``threads`` threads for this run (numba's setting is per calling thread).

    A worker process may have imported numba before its nanny set NUMBA_NUM_THREADS: a process
    spawned by a console script (``sphflow pipeline quick``) imports that script again as its
    main module, and it imports numba, whose configuration then holds the machine's default.
    numba reads the environment again at every compile and refuses a thread count other than
    the one its pool was launched with, so the first kernel compiled in such a worker failed the
    run. Re-reading the configuration before the pool is launched makes both agree.
    """
    if not threads:
        return
    os.environ.setdefault("NUMBA_NUM_THREADS", str(threads))
    try:
        import numba
    except ImportError:
        return
    numba.config.reload_config()
    numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))


def _append_traceback(log_path: Path, task: RunTask, err: BaseException) -> None:
    try:
        with open(log_path, "a") as log:
            log.write(f"\n--- infrastructure failure of run {task.run_id} ({task.label}) "
                      f"at {time.strftime('%Y-%m-%d %H:%M:%S')} ---\n")
            log.write("".join(traceback.format_exception(err)))
    except OSError:
        pass


def _failed(task: RunTask, err: BaseException, seconds: float = 0.0) -> RunOutcome:
    return RunOutcome(task.run_id, task.label, "failed", None, seconds, f"{type(err).__name__}: {err}")


# --------------------------------------------------------------------------- serial


class SerialExecutor:
    """Runs tasks one by one in this process, in the order they were submitted."""

    name = "serial"

    def __init__(self, run_function: Callable | None = None, retries: int = 2, checkpoint_every: float | None = None):
        self.run_function = run_function
        self.retries = retries
        self.checkpoint_every = checkpoint_every
        self._queue: deque[RunTask] = deque()

    @property
    def slots(self) -> int:
        return 1

    def describe(self) -> str:
        return "serial executor (this process)"

    def submit(self, task: RunTask) -> None:
        self._queue.append(task)

    def in_flight(self) -> int:
        return len(self._queue)

    def next_done(self, timeout: float | None = None) -> list[tuple[RunTask, RunOutcome]]:
        """Run the next task to its end (the timeout does not apply: a run cannot be paused)."""
        if not self._queue:
            return []
        task = self._queue.popleft()
        start = time.perf_counter()
        for attempt in range(self.retries + 1):
            try:
                return [(task, execute_run(task, self.run_function, self.checkpoint_every))]
            except Exception as err:
                if attempt == self.retries:
                    return [(task, _failed(task, err, time.perf_counter() - start))]
        raise AssertionError("unreachable")

    def cancel_all(self) -> None:
        self._queue.clear()

    def abandon(self) -> None:
        """After Ctrl-C: drop the queue (the run in progress was already interrupted)."""
        self.cancel_all()

    def close(self) -> None:
        self.cancel_all()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# --------------------------------------------------------------------------- dask


def local_cluster_shape(workers: int | None = None, threads_per_worker: int | None = None,
                        cpus: int | None = None) -> tuple[int, int]:
    """(workers, threads per worker) with workers x threads = the machine's cores by default."""
    cpus = cpus or os.cpu_count() or 1
    for name, value in (("--workers", workers), ("--threads-per-worker", threads_per_worker)):
        if value is not None:
            check_range(name, value, lambda v: v >= 1, "an integer >= 1", integer=True)
    if workers and threads_per_worker:
        return workers, threads_per_worker
    if workers:
        return workers, max(1, cpus // workers)
    if threads_per_worker:
        return max(1, cpus // threads_per_worker), threads_per_worker
    return cpus, 1


def visible_gpus() -> tuple[str, ...]:
    """The GPUs this process may use, one CUDA_VISIBLE_DEVICES entry each (an index or a UUID).

    CUDA_VISIBLE_DEVICES when it is set (a batch scheduler's allocation, or the user's choice;
    empty or -1 hides every GPU, and CUDA ignores the entries from the first invalid one on);
    otherwise the devices numba-cuda counts (its driver, without creating a context), as
    indices; none without numba-cuda or a driver.
    """
    listed = os.environ.get("CUDA_VISIBLE_DEVICES")
    if listed is not None:
        entries = []
        for entry in (e.strip() for e in listed.split(",")):
            if not re.fullmatch(r"[0-9]+|(?:GPU|MIG)-[0-9A-Za-z/-]+", entry or ""):
                break
            entries.append(entry)
        return tuple(entries)
    try:
        from numba import cuda

        if not cuda.is_available():
            return ()
        return tuple(str(i) for i in range(len(cuda.gpus)))
    except Exception:  # no numba-cuda, a broken driver: no GPU to place runs on
        return ()


def gpu_worker_devices(workers: int | None, devices) -> tuple[str, ...]:
    """The device of each local worker when the runs use the CUDA backend: worker i gets
    ``devices[i]`` (a CUDA_VISIBLE_DEVICES entry), one worker per device by default.

    Raises ValueError before anything starts when there is no device, or when ``--workers``
    asks for more workers than devices (two runs would share a GPU and its memory).
    """
    devices = tuple(str(d) for d in devices)
    if not devices:
        raise ValueError("numerics.backend = 'cuda': this machine shows no GPU to place the study's runs on "
                         "(CUDA_VISIBLE_DEVICES and numba.cuda list none); run the sweep where "
                         "`python -c 'from numba import cuda; cuda.detect()'` lists a GPU, or use "
                         "numerics.backend = 'cpu'")
    if workers is None:
        return devices
    check_range("--workers", workers, lambda v: 1 <= v <= len(devices),
                f"an integer in 1..{len(devices)} (one run per GPU; this machine shows {len(devices)}: "
                f"CUDA_VISIBLE_DEVICES {','.join(devices)})", integer=True, context="for a study on the CUDA backend")
    return devices[:workers]


def _pinned_cluster_class():
    from distributed import LocalCluster

    class PinnedGPUCluster(LocalCluster):
        """A LocalCluster whose worker i sees only GPU ``devices[i]``: CUDA_VISIBLE_DEVICES in the
        environment its nanny starts the worker process with (see the module docstring)."""

        def __init__(self, devices, **kwargs):
            self.devices = tuple(devices)
            super().__init__(n_workers=0, **kwargs)
            self.scale(len(self.devices))
            self.sync(self._correct_state)  # start them now, raising if one fails (as LocalCluster does)

        def new_worker_spec(self):
            free = [i for i in range(len(self.devices)) if i not in self.worker_spec]
            if not free:
                raise ValueError(f"every GPU of this cluster has its worker already: {', '.join(self.devices)}")
            spec = dict(self.new_spec)
            options = dict(spec["options"])
            options["env"] = {**options.get("env", {}), "CUDA_VISIBLE_DEVICES": self.devices[free[0]]}
            spec["options"] = options
            return {free[0]: spec}

    return PinnedGPUCluster


def _dashboard(address: str | None) -> str | None:
    """The dashboard needs bokeh; without it, none is started rather than a warning printed."""
    if not address or address.lower() in ("none", "off"):
        return None
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return None
    return address


class DaskExecutor:
    """Runs tasks on dask.distributed: a local cluster by default, or an existing scheduler.

    ``client`` may be given (an already connected ``distributed.Client``, e.g. to a
    dask-jobqueue cluster; the executor closes it only with ``own_client``); otherwise
    ``scheduler`` (an address such as tcp://host:8786) is connected to, or a ``LocalCluster``
    of processes is started, listening on 127.0.0.1 only, with the dashboard on
    ``dashboard_address`` (127.0.0.1 unless told otherwise).
    ``one_run_per_worker`` says whether tasks ask for the ``run=1`` resource; by default
    yes on the local cluster, and on an existing one if every worker offers it.
    ``gpus`` (CUDA_VISIBLE_DEVICES entries; local cluster only) pins one worker to each: the
    cluster then has ``len(gpus)`` workers (:func:`gpu_worker_devices` chooses them).
    """

    name = "dask"

    def __init__(self, client=None, *, scheduler: str | None = None, workers: int | None = None,
                 threads_per_worker: int | None = None, dashboard_address: str | None = "127.0.0.1:8787",
                 retries: int = 2, run_function: Callable | None = None, one_run_per_worker: bool | None = None,
                 checkpoint_every: float | None = None, own_client: bool | None = None, gpus=None):
        from distributed import Client, LocalCluster

        self.retries = retries
        self.checkpoint_every = checkpoint_every
        self.run_function = run_function
        self._cluster = None
        self._own_client = client is None if own_client is None else own_client
        self._futures: dict = {}
        self._has_dashboard = client is not None or bool(scheduler)
        self.gpus = tuple(gpus) if gpus else ()
        if self.gpus and (client is not None or scheduler):
            raise ValueError("gpus pins the workers of the local cluster; a cluster started elsewhere pins its own "
                             "(one GPU per worker: CUDA_VISIBLE_DEVICES=i dask worker ..., or --gres=gpu:1 per job)")
        if client is not None:
            self.client = client
        elif scheduler:
            self.client = Client(scheduler)
        else:
            if self.gpus and workers is not None and workers != len(self.gpus):
                raise ValueError(f"workers = {workers!r} with {len(self.gpus)} GPU(s): one worker per GPU")
            n, threads = local_cluster_shape(len(self.gpus) if self.gpus else workers, threads_per_worker)
            dashboard = _dashboard(dashboard_address)
            self._has_dashboard = dashboard is not None
            options = dict(threads_per_worker=threads, processes=True, host="127.0.0.1",
                           dashboard_address=dashboard, resources={RUN_RESOURCE: 1},
                           env={"NUMBA_NUM_THREADS": str(threads)})
            if dashboard is None:
                # the scheduler serves its health and metrics routes even without a dashboard, on
                # 8787 unless told: a free port instead, so that two sweeps at once (the test
                # suite's workers) do not warn "Port 8787 is already in use"
                options["scheduler_kwargs"] = {"dashboard_address": "127.0.0.1:0"}
            if self.gpus:
                self._cluster = _pinned_cluster_class()(self.gpus, **options)
            else:
                self._cluster = LocalCluster(n_workers=n, **options)
            self.client = Client(self._cluster)
        if one_run_per_worker is None:
            one_run_per_worker = self._cluster is not None or self._workers_offer_run_resource()
        self.one_run_per_worker = one_run_per_worker

    def _workers_offer_run_resource(self) -> bool:
        workers = self.client.scheduler_info().get("workers", {})
        return bool(workers) and all(w.get("resources", {}).get(RUN_RESOURCE) == 1 for w in workers.values())

    @property
    def slots(self) -> int:
        """Runs that can execute at once on the workers connected now (at least 1)."""
        workers = self.client.scheduler_info().get("workers", {}).values()
        if self.one_run_per_worker:
            return max(1, len(workers))
        return max(1, sum(w.get("nthreads", 1) for w in workers))

    def describe(self) -> str:
        workers = self.client.scheduler_info().get("workers", {}).values()
        threads = sorted({w.get("nthreads", 1) for w in workers})
        where = "local cluster" if self._cluster is not None else f"scheduler {self.client.scheduler.address}"
        text = f"dask {where}: {len(workers)} worker(s) x {'/'.join(map(str, threads)) or '?'} thread(s)"
        link = getattr(self.client, "dashboard_link", None) if self._has_dashboard else None
        if link:
            text += f", dashboard {link}"
        if self.gpus:
            text += f"; one GPU per worker (CUDA_VISIBLE_DEVICES {', '.join(self.gpus)})"
        if not self.one_run_per_worker:
            text += f"; workers lack the '{RUN_RESOURCE}=1' resource, so a worker runs up to nthreads runs at once"
        return text

    def submit(self, task: RunTask) -> None:
        resources = {RUN_RESOURCE: 1} if self.one_run_per_worker else None
        future = self.client.submit(execute_run, task, self.run_function, self.checkpoint_every, key=f"run-{task.run_id}-{uuid.uuid4().hex[:8]}",
                                    pure=False, retries=self.retries, resources=resources)
        self._futures[future] = task

    def in_flight(self) -> int:
        return len(self._futures)

    def next_done(self, timeout: float | None = None) -> list[tuple[RunTask, RunOutcome]]:
        """Outcomes of the tasks that finished, waiting up to ``timeout`` s for the first one."""
        from distributed import wait

        if not self._futures:
            return []
        try:
            done, _ = wait(list(self._futures), timeout=timeout, return_when="FIRST_COMPLETED")
        except TimeoutError:
            return []
        out = []
        for future in done:
            task = self._futures.pop(future)
            out.append((task, self._outcome(task, future)))
        return out

    @staticmethod
    def _outcome(task: RunTask, future) -> RunOutcome:
        if future.status == "finished":
            return future.result()
        if future.status == "error":
            return _failed(task, future.exception())
        return RunOutcome(task.run_id, task.label, "failed", message=f"dask future {future.status}")

    def cancel_all(self) -> None:
        if self._futures:
            self.client.cancel(list(self._futures), force=True)
            self._futures.clear()

    def abandon(self) -> None:
        """After Ctrl-C: cancel everything and stop the local workers now, not after their runs.

        A run in flight cannot be paused; its worker is closed with a short grace period
        (a run file is written atomically, so nothing half-written takes the final name).
        Workers of a cluster this executor did not start are left alone.
        """
        self.cancel_all()
        if self._cluster is not None:
            logging.getLogger("distributed").setLevel(logging.ERROR)  # "lost tasks" warnings: expected now
            for nanny in list(self._cluster.workers.values()):
                try:
                    self._cluster.sync(nanny.close, timeout=1.0)
                except Exception:  # already gone, or closing: the cluster close below finishes it
                    pass

    def close(self) -> None:
        try:
            self.cancel_all()
        finally:
            if self._own_client:
                self.client.close()
            if self._cluster is not None:
                self._cluster.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


__all__ = ["RunTask", "RunOutcome", "RunFileError", "RUN_RESOURCE", "ELSEWHERE", "default_run_function",
           "load_run_function",
           "accepts_keyword", "execute_run", "SerialExecutor", "DaskExecutor", "local_cluster_shape", "visible_gpus",
           "gpu_worker_devices"]
