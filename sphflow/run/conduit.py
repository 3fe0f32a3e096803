"""The conduit run kind (pipe bend, straight pipe): build, simulate with probes, stop when
steady, classify, write the run file.

A numerical failure is a result: the run is classified ``unstable`` with its reason and its
file is still written. Only infrastructure errors (a bad path, a killed process) raise, so a
study may retry them. The file is written atomically, so a run killed mid-way leaves no file at
``run_path``, only its last checkpoint, from which running it again goes on
(sphflow.io.checkpoint). The parts: the probe record (:mod:`.recorder`), what a checkpoint
holds (:mod:`.run_state`) and when it is written (:mod:`.checkpoint_timing`), the stop on a
signal (:mod:`.stop_signals`), and the results and the run file's dataset (:mod:`.results`).
"""

from __future__ import annotations

import json
import sys
import time as _time
from pathlib import Path

import numba

from ..api import build_simulation
from ..config import RunConfig, run_id, validate
from ..diagnostics.classify import FLOW_CLASSES
from ..diagnostics.loss import read_reference_profile
from ..io.checkpoint import DEFAULT_EVERY_S as DEFAULT_CHECKPOINT_EVERY_S
from ..io.checkpoint import checkpoint_path, read_checkpoint, remove_checkpoint
from ..io.gauge_cache import GaugeCache, inflow_key
from ..io.runfile import write_run_file
from ..io.runlog import RunLog
from ..sph.simulation import NumericalFailure
from ..sph.state import FLUID
from .checkpoint_timing import Checkpointer
from .progress import progress_printer
from .recorder import Recorder
from .results import results_dataset
from .run_state import RunState
from .snapshots import SnapshotWriter
from .stop_signals import StopSignals


def run_conduit(config: RunConfig, run_path, log_path=None, reference_profile=None,
                progress: bool = False, allow_unsafe=(), gauge_cache=None,
                checkpoint_every: float = DEFAULT_CHECKPOINT_EVERY_S, resume: bool = True) -> str:
    """Run the conduit ``config``, write its netCDF file at ``run_path``, return the flow class name.

    The arguments are those of :func:`sphflow.run.run_one`, which hands conduit configurations
    here. Ctrl-C and SIGTERM stop the run at the end of a step, after a checkpoint (StopSignals).
    """
    validate(config, allow_unsafe=allow_unsafe)
    if not (checkpoint_every >= 0.0):
        raise ValueError(f"checkpoint_every = {checkpoint_every!r} is out of range: allowed >= 0 s (0 = never)")
    run_path = Path(run_path)
    rid = run_id(config)
    reference = read_reference_profile(reference_profile) if reference_profile else None
    checkpoint = checkpoint_path(run_path)
    log = RunLog(log_path) if log_path is not None else None
    cache = GaugeCache(gauge_cache if gauge_cache is not None else run_path.parent / "gauge_cache")
    t_end = config.time.t_end
    cpu_started = _time.process_time()  # this process's CPU time over the run (all threads), for cpu_time_s
    with StopSignals() as signals:
        run, started = _open_run(config, run_path, rid, checkpoint, resume, log, allow_unsafe, cache, progress)
        sim, recorder, controller = run.sim, run.recorder, run.controller
        show = progress_printer(sys.stderr, t_end) if progress else None
        write_due_checkpoint = Checkpointer(checkpoint, rid, checkpoint_every, log, started)

        def stop(s) -> bool:
            if show:
                show(s)
            if log:
                log.update(s, t_end, controller)
            if run.snapshots:
                run.snapshots(s)
            if recorder.should_stop(s):
                return True
            if signals.received:
                write_due_checkpoint.write(run)
                where = f"checkpoint {checkpoint}" if checkpoint_every else "no checkpoint (--checkpoint-every 0)"
                message = (f"run {rid} stopped by {signals.received} at t = {s.time:.4f} s, step {s.steps}; "
                           f"{where}; run it again to go on")
                if log:
                    log.write(message)
                raise KeyboardInterrupt(message)
            write_due_checkpoint(run)
            return False

        failure = ""
        try:
            sim.run(t_end, sample=recorder.sample, sample_interval=config.time.output_interval,
                    max_steps=config.time.max_steps, stop=stop,
                    first_sample=sim.next_sample if run.resumed_at else None)
        except (NumericalFailure, FloatingPointError, ZeroDivisionError) as err:
            failure = f"{type(err).__name__}: {err}"
    if show:
        print(file=sys.stderr)
    wall = _time.perf_counter() - started
    ds, summary = results_dataset(config, run.setup, sim, recorder, failure, reference, reference_profile, wall)
    ds.attrs["allow_unsafe"] = json.dumps(list(allow_unsafe))
    ds.attrs["resumed_at_s"] = json.dumps(run.resumed_at)
    ds.attrs["cpu_time_s"] = _time.process_time() - cpu_started
    summary["resumed_at_s"] = run.resumed_at
    write_run_file(ds, run_path)
    remove_checkpoint(checkpoint)
    _update_gauge_cache(run, cache, rid, failure)
    if log:
        if controller is not None:
            log.update(sim, t_end, controller)  # a last decision of the gauge match
        log.finish(summary, FLOW_CLASSES[summary["flow_class"]])
    return FLOW_CLASSES[summary["flow_class"]]


def _start_run(config: RunConfig, run_path: Path, allow_unsafe, cache: GaugeCache) -> RunState:
    sim, setup = build_simulation(config, allow_unsafe=allow_unsafe)
    run = RunState(sim, setup, Recorder(config, setup, initial_fluid=sim.state.count(FLUID)),
                   SnapshotWriter(config, run_path) if config.output.vtk_snapshots else None)
    run.gauge_cache_key, run.gauge_cached = _start_from_gauge_cache(config, run.controller, cache, sim)
    return run


def _open_run(config, run_path, rid, checkpoint, resume, log, allow_unsafe, cache, progress):
    """The run from its checkpoint if there is a usable one, else built fresh; with the
    perf_counter origin of its wall time (earlier attempts' kept work included)."""
    run, why = read_checkpoint(checkpoint, rid) if resume else (None, "")
    if run is not None and not isinstance(run, RunState):
        run, why = None, f"checkpoint {checkpoint} ignored: it holds a {type(run).__name__}, not a RunState"
    if why:
        print(f"sphflow: {why}; the run starts from t = 0", file=sys.stderr)
        if log:
            log.write(why)
    if not resume:
        remove_checkpoint(checkpoint)
    started = _time.perf_counter()
    threads = numba.get_num_threads()
    if run is None:
        run = _start_run(config, run_path, allow_unsafe, cache)
        if log:
            log.start(rid, run.sim, config.numerics.dp, config.time.t_end, threads)
        return run, started
    run.resumed_at.append(run.sim.time)
    if log:
        log.resumed(rid, run.sim, checkpoint, config.time.t_end, threads, run.wall_before, *run.log_gauge)
    if progress:
        print(f"sphflow: resumed from {checkpoint} at t = {run.sim.time:.4f} s", file=sys.stderr)
    return run, started - run.wall_before


def _update_gauge_cache(run: RunState, cache: GaugeCache, rid: str, failure: str) -> None:
    """A matched column goes into the cache; a cached start that had to correct further found a
    better column, which replaces the entry."""
    controller, cached = run.controller, run.gauge_cached
    if controller is None or not controller.matched or failure or (cached is not None and not controller.corrections):
        return
    try:
        cache.store(run.gauge_cache_key, {**controller.record(), "run_id": rid})
    except OSError as err:  # a cache that cannot be written costs time, never a result
        print(f"sphflow: gauge cache not written ({err})", file=sys.stderr)


def _start_from_gauge_cache(config, controller, cache, sim) -> tuple[str, dict | None]:
    """Start the gauge match from a cached column if there is one; returns (key, entry)."""
    if controller is None:
        return "", None
    key = inflow_key(config)
    cached = cache.lookup(key)
    if cached is not None:
        try:
            controller.start_from(cached["particles_per_slice"], sim, f"cache {cache.path(key)}")
        except ValueError as err:  # an entry that does not fit this lattice (edited by hand): a miss
            print(f"sphflow: gauge cache entry {cache.path(key)} ignored ({err})", file=sys.stderr)
            cached = None
    return key, cached
