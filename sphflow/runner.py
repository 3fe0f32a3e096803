"""One run end to end: build, simulate with probes, stop when steady, classify, write the file.

:func:`run_one` is what ``sphflow run``, the study executors and cluster jobs call. A numerical
failure is a result: the run is classified ``unstable`` with its reason and its file is still
written. Only infrastructure errors (a bad path, a killed process) raise, so a study may retry
them. The file is written atomically, so a run killed mid-way leaves no file at ``run_path``,
only its last checkpoint, from which running it again goes on (sphflow.io.checkpoint).
"""

from __future__ import annotations

import json
import math
import pickle
import signal
import sys
import threading
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numba
import numpy as np

from .api import build_simulation
from .config import RunConfig, run_id, to_dict, validate
from .diagnostics.classify import FLOW_CLASSES, UNSTABLE
from .diagnostics.loss import profile_cv_rmse, read_reference_profile
from .diagnostics.steady import SteadyDetector
from .diagnostics.summary import window_results
from .hydraulics import measured_froude_number
from .io.checkpoint import DEFAULT_EVERY_S as DEFAULT_CHECKPOINT_EVERY_S
from .io.checkpoint import checkpoint_path, read_checkpoint, remove_checkpoint, write_checkpoint
from .io.gauge_cache import GaugeCache, inflow_key
from .io.runfile import build_run_dataset, write_run_file
from .io.runlog import RunLog, progress_line
from .scenes.conduit import is_inflow_test, require_run_scene
from .sph.simulation import NumericalFailure
from .sph.state import FLUID

#: A fluid speed above this multiple of the scene's energy bound is a blow-up.
SPEED_BLOWUP_FACTOR = 5.0


@dataclass
class Recorder:
    """Samples a conduit run's probes every output interval and watches for steadiness."""

    config: RunConfig
    setup: object
    samples: dict = field(default_factory=lambda: {k: [] for k in (
        "time", "surface_elevation", "crown_wetted", "gauge_depth", "inflow_discharge", "outflow_discharge",
        "specific_energy", "active_particles", "leaked_particles", "max_density_deviation", "dry_arc_dp")})
    initial_fluid: int = 0
    gauge_discharge: list = field(default_factory=list)
    """Discharge through the gauge section (velocity-weighted, unlike the quantised crossing
    counts of inflow_discharge); its steady mean is the achieved discharge."""

    def __post_init__(self):
        facts = self.setup.facts
        self.probe = facts.probe
        self.sections = facts.sections
        self.kinds = np.array([sec.kind for sec in self.sections])
        self.theta = np.array([sec.theta_deg for sec in self.sections], dtype=np.float64)
        self.s = np.array([sec.s for sec in self.sections], dtype=np.float64)
        self.gauge = int(np.flatnonzero(self.kinds == "gauge")[0])
        t, dp = self.config.time, self.config.numerics.dp
        window = max(1, int(round(t.steady_window / t.output_interval)))
        watch = facts.watch
        self.earliest_stop = watch.earliest_stop(t.min_time)
        min_samples = int(math.ceil(self.earliest_stop / t.output_interval)) + 1
        self.watched = watch.watched
        self.detector = SteadyDetector(window, t.steady_tolerance_dp * dp, min_samples, t.steady_noise_z)
        self.window = window
        self.speed_limit = SPEED_BLOWUP_FACTOR * self.config.scene.max_flow_speed(self.config)
        self.particle_volume = dp**3
        self._last = (0.0, 0, 0)
        # While the gauge-depth match may still change the inflow, and until its last change
        # has been carried past the farthest watched section, no window counts as steady.
        self.controller = facts.gauge_controller
        self.carry_time = watch.carry_time

    def sample(self, sim) -> None:
        state, facts = sim.state, self.setup.facts
        probe = self.probe.sample(state)
        n = state.n_active
        fluid = state.kind[:n] == FLUID
        rho = state.rho[:n][fluid]
        speed2 = state.vx[:n][fluid] ** 2 + state.vy[:n][fluid] ** 2 + state.vz[:n][fluid] ** 2
        entered, left = facts.inflow.entered, facts.outflow.left_outflow
        t_last, entered_last, left_last = self._last
        dt = sim.time - t_last
        rec = self.samples
        rec["time"].append(sim.time)
        rec["surface_elevation"].append(probe["surface_elevation"])
        rec["crown_wetted"].append(probe["crown_wetted"])
        rec["gauge_depth"].append(probe["depth"][self.gauge])
        self.gauge_discharge.append(probe["discharge"][self.gauge])
        rec["specific_energy"].append(probe["specific_energy"])
        rec["dry_arc_dp"].append(probe["dry_arc_dp"])
        vol = self.particle_volume
        rec["inflow_discharge"].append((entered - entered_last) * vol / dt if dt > 0 else math.nan)
        rec["outflow_discharge"].append((left - left_last) * vol / dt if dt > 0 else math.nan)
        rec["active_particles"].append(float(np.count_nonzero(fluid)))
        rec["leaked_particles"].append(float(self.leaked(sim)))
        rho0 = self.config.fluid.rho0
        rec["max_density_deviation"].append(float(np.max(np.abs(rho / rho0 - 1.0))) if rho.size else math.nan)
        self._last = (sim.time, entered, left)
        if speed2.size and not float(np.max(speed2)) <= self.speed_limit**2:  # also catches NaN
            raise NumericalFailure(f"velocity blow-up at t = {sim.time:.4g} s: max fluid speed "
                                   f"{math.sqrt(float(np.max(speed2))):.3g} m/s > {self.speed_limit:.3g} m/s")
        c = self.controller
        if c is not None and (not c.done or sim.time < c.last_change + self.carry_time):
            self.detector.restart()
        signal = np.concatenate([probe["surface_elevation"][self.watched].ravel(), [probe["depth"][self.gauge]]])
        self.detector.add(signal)

    def leaked(self, sim) -> int:
        return sim.lost_left_domain + sim.lost_bad_density + self.probe.leaked(sim.state)

    def should_stop(self, sim) -> bool:
        t = self.config.time
        if t.stop_when_steady and self.detector.steady_at is not None and sim.time >= self.earliest_stop:
            return True
        # Leaks are counted at the samples only: locating every fluid particle each step would
        # cost more than the step itself on small scenes.
        leaked = self.samples["leaked_particles"]
        entered = max(self.setup.facts.inflow.entered + self.initial_fluid, 1)
        return bool(leaked) and leaked[-1] > 0.05 * entered  # hopeless; classify() will call it unstable

    def arrays(self) -> dict[str, np.ndarray]:
        out = {}
        n_sec = len(self.sections)
        shapes = {"surface_elevation": (0, n_sec, 2), "crown_wetted": (0, n_sec), "specific_energy": (0, n_sec),
                  "dry_arc_dp": (0, n_sec)}
        for key, values in self.samples.items():
            out[key] = np.asarray(values, dtype=np.float64) if values else np.zeros(shapes.get(key, (0,)))
        return out


def _progress_printer(stream, t_end: float) -> Callable:
    """The progress line of ``sphflow run`` on stderr, at most once a second."""
    started = _time.perf_counter()
    last = [0.0]
    end = "\r" if stream.isatty() else "\n"

    def show(sim) -> None:
        now = _time.perf_counter()
        if now - last[0] < 1.0 and sim.time < t_end:
            return
        last[0] = now
        print(f"  {progress_line(sim, t_end, now - started)}", end=end, file=stream, flush=True)

    return show


@dataclass
class RunState:
    """A run as it stands at the end of a time step: what a checkpoint holds (sphflow.io.checkpoint).

    The simulation carries the particles, counters and next sample time; the set-up its open
    boundaries and gauge controller (also hooked into the simulation: one object graph, so
    one pickle keeps them shared); the recorder its samples and steady-state detector.
    """

    sim: object
    setup: object
    recorder: Recorder
    snapshots: "SnapshotWriter | None" = None
    gauge_cache_key: str = ""
    gauge_cached: dict | None = None
    """The gauge-cache entry the run started from (None: it found its column itself)."""
    resumed_at: list = field(default_factory=list)
    """Simulated times [s] at which the run went on from a checkpoint."""
    wall_before: float = 0.0
    """Wall time [s] of the work kept, up to the checkpoint."""
    log_gauge: tuple = (0, False)
    """How much of the gauge match the log holds already (RunLog.gauge_state)."""

    @property
    def controller(self):
        return self.setup.facts.gauge_controller


def _start_run(config: RunConfig, run_path: Path, allow_unsafe, cache: GaugeCache) -> RunState:
    sim, setup = build_simulation(config, allow_unsafe=allow_unsafe)
    run = RunState(sim, setup, Recorder(config, setup, initial_fluid=sim.state.count(FLUID)),
                   SnapshotWriter(config, run_path) if config.output.vtk_snapshots else None)
    run.gauge_cache_key, run.gauge_cached = _start_from_gauge_cache(config, run.controller, cache, sim)
    return run


class _Checkpointer:
    """Writes the run's checkpoint every ``every_s`` seconds of wall time (0: never)."""

    def __init__(self, path: Path, rid: str, every_s: float, log: RunLog | None, started: float):
        self.path, self.rid, self.every_s, self.log, self.started = path, rid, every_s, log, started
        self.last = _time.perf_counter()

    def __call__(self, run: RunState) -> None:
        if self.every_s and _time.perf_counter() - self.last >= self.every_s:
            self.write(run)

    def write(self, run: RunState) -> None:
        if not self.every_s:
            return
        sim = run.sim
        run.wall_before = _time.perf_counter() - self.started
        run.log_gauge = self.log.gauge_state() if self.log else (0, False)
        try:
            size = write_checkpoint(self.path, self.rid, run, simulated_time_s=sim.time, steps=sim.steps,
                                    wall_time_s=run.wall_before)
        except (OSError, pickle.PicklingError) as err:  # a lost checkpoint costs a restart, never the run
            print(f"sphflow: checkpoint {self.path} not written ({err})", file=sys.stderr)
        else:
            if self.log:
                self.log.write(f"checkpoint at t = {sim.time:.4f} s, step {sim.steps}: {self.path.name}, "
                               f"{size / 1e6:.1f} MB")
        self.last = _time.perf_counter()


class _StopSignals:
    """SIGTERM or SIGINT during a run: finish the step under way, checkpoint, then stop.

    A batch scheduler sends SIGTERM before it kills a job at its time limit (SLURM then waits
    KillWait, 30 s by default, before SIGKILL), and Ctrl-C sends SIGINT. Either way the run
    ends its step (a fraction of a second), writes its checkpoint and raises
    KeyboardInterrupt, so that running it again loses nothing. A second signal stops at once.
    Only in the main thread: in a dask worker's thread the signals are the worker's business,
    and the periodic checkpoints cover it. A signal the process ignores (SIGINT in a
    background job) stays ignored.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.received = ""
        self.saved = {}

    def _handle(self, signum, frame) -> None:
        if self.received:
            raise KeyboardInterrupt(f"{self.received}, then {signal.Signals(signum).name}: stopped at once")
        self.received = signal.Signals(signum).name

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                previous = signal.getsignal(sig)
                if previous is not signal.SIG_IGN:
                    self.saved[sig] = previous
                    signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc) -> None:
        for sig, previous in self.saved.items():
            signal.signal(sig, previous)


def run_one(config: RunConfig, run_path, log_path=None, reference_profile=None,
            progress: bool = False, allow_unsafe=(), gauge_cache=None,
            checkpoint_every: float = DEFAULT_CHECKPOINT_EVERY_S, resume: bool = True) -> str:
    """Run ``config``, write its netCDF file at ``run_path``, return the flow class name.

    ``allow_unsafe`` lets named safety checks of :func:`sphflow.config.validate` pass (the
    stability study's too-low speed of sound); it is recorded in the run file. The summary is
    appended to ``log_path`` with the run's progress as it goes (sphflow.io.runlog), so that a
    long run can be followed and the record of earlier attempts survives a retry.
    ``gauge_cache`` is the folder of matched buffer columns (default: ``gauge_cache`` beside
    the run file; see sphflow.io.gauge_cache).

    Every ``checkpoint_every`` seconds of wall time (0: never) the run is checkpointed beside
    its file; with ``resume`` a checkpoint of the same run left by a killed attempt is picked
    up and the run goes on from it (sphflow.io.checkpoint). ``wall_time_s`` then counts the
    wall time of the work kept, and ``resumed_at_s`` lists the simulated times it resumed at.
    Ctrl-C and SIGTERM stop the run at the end of a step, after a checkpoint (_StopSignals).

    A channel_2d configuration (the seed's 2D inflow test) is run by
    :func:`sphflow.run.inflow_2d.run_inflow_one` instead, which returns "stable" or "unstable".
    """
    if is_inflow_test(config):
        from .run.inflow_2d import run_inflow_one

        return run_inflow_one(config, run_path, log_path, reference_profile, progress, allow_unsafe, gauge_cache,
                              checkpoint_every, resume)
    validate(config, allow_unsafe=allow_unsafe)
    require_run_scene(config)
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
    with _StopSignals() as signals:
        run, started = _open_run(config, run_path, rid, checkpoint, resume, log, allow_unsafe, cache, progress)
        sim, recorder, controller = run.sim, run.recorder, run.controller
        show = _progress_printer(sys.stderr, t_end) if progress else None
        write_due_checkpoint = _Checkpointer(checkpoint, rid, checkpoint_every, log, started)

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
    ds, summary = _results_dataset(config, run.setup, sim, recorder, failure, reference, reference_profile, wall)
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


def _results_dataset(config, setup, sim, recorder, failure, reference, reference_path, wall):
    facts = setup.facts
    arrays = recorder.arrays()
    n_samples = len(arrays["time"])
    steady = recorder.detector.steady_slice()
    dp, D = config.numerics.dp, facts.diameter
    entered = facts.inflow.entered + recorder.initial_fluid
    leaked = int(arrays["leaked_particles"][-1]) if n_samples else 0
    found = window_results(
        arrays=arrays, gauge_discharge=np.asarray(recorder.gauge_discharge, dtype=np.float64), steady=steady,
        window=recorder.window, theta_deg=recorder.theta, section_kind=recorder.kinds, s=recorder.s,
        gauge=recorder.gauge, h0=facts.h0, diameter=D, dp=dp, t_end=config.time.t_end,
        invert_z=facts.centreline.invert_z, mean_velocity=facts.mean_velocity, gravity=config.fluid.gravity,
        failure=failure, leaked=leaked, entered=entered)
    flow_class, angles, evidence = found.flow_class, found.angles, found.evidence
    mean_surface, mean_energy, xi = found.mean_surface, found.mean_energy, found.xi
    gauge_mean, discharge_mean = found.gauge_mean, found.discharge_mean
    cv = math.nan
    if reference is not None and flow_class != UNSTABLE:
        axis, positions, z_ref = reference
        cv, why = profile_cv_rmse(axis, positions, z_ref, recorder.theta, recorder.s, mean_surface[:, 0])
        if why:
            evidence["cv_rmse"] = why
    results = {"flow_class": int(flow_class), "beta": angles["beta_invert"], **angles, "xi": xi, "cv_rmse": cv,
               "steady_from": float(arrays["time"][steady.start]) if steady is not None else math.nan,
               "gauge_depth_mean": gauge_mean, "discharge_mean": discharge_mean,
               **achieved_inflow(gauge_mean, discharge_mean, facts.h0, D, config.fluid.gravity,
                                 config.scene.gauge_tolerance)}
    particles = int(np.max(arrays["active_particles"])) if n_samples else sim.state.count(FLUID)
    attrs = {
        "run_id": run_id(config), "parameters": to_dict(config), "status": "complete",
        "failure_reason": failure or evidence.get("reason", "") if flow_class == UNSTABLE else "",
        "classification_evidence": evidence, "wall_time_s": wall, "steps": sim.steps,
        "particles": sim.state.n_active, "particle_steps": sim.particle_steps,
        "simulated_time_s": sim.time,
        "title": f"sphflow run {run_id(config)}: {config.scene.name}",
        "prescribed_discharge": facts.discharge, "h0": facts.h0, "buffer_rows": facts.buffer_rows,
        "buffer_velocity": facts.inflow.velocity, "fluid_particles_max": particles,
        "pair_interactions": sim.pair_interactions,
        "gauge_matching": gauge_matching_record(config, facts),
        "numba_threads": numba.get_num_threads(),
    }
    if reference_path:
        attrs["reference_profile"] = str(reference_path)
    ds = build_run_dataset(
        time=arrays["time"], s=recorder.s, theta_deg=recorder.theta, section_kind=recorder.kinds,
        series={k: v for k, v in arrays.items() if k != "time"},
        means={"mean_surface_elevation": mean_surface, "mean_specific_energy": mean_energy},
        results=results, attrs=attrs, snapshot=section_snapshot(facts.probe, sim.state, recorder.kinds))
    summary = {**results, "run_id": attrs["run_id"], "wall_time_s": wall, "steps": sim.steps,
               "particle_steps": sim.particle_steps, "simulated_time_s": sim.time,
               "failure_reason": attrs["failure_reason"], "evidence": evidence,
               "particle_steps_per_second": sim.particle_steps / wall if wall > 0 else math.nan}
    return ds, summary


def achieved_inflow(gauge_mean: float, discharge_mean: float, h0: float, diameter: float, gravity: float,
                    tolerance: float) -> dict:
    """The inflow the run achieved at its gauge (steady-window means), against the nominal one:
    h0/D and Fr0 = Q / sqrt(g D h^4) from the measured depth and discharge, and whether the
    depth is within the gauge tolerance of h0 (1/0; NaN when the run has no steady mean)."""
    if not (math.isfinite(gauge_mean) and gauge_mean > 0.0):
        return {"h0_over_D_achieved": math.nan, "froude_achieved": math.nan, "gauge_met": math.nan}
    return {"h0_over_D_achieved": gauge_mean / diameter,
            "froude_achieved": measured_froude_number(discharge_mean, gauge_mean, diameter, gravity),
            "gauge_met": float(abs(gauge_mean / h0 - 1.0) <= tolerance)}


def section_snapshot(probe, state, kinds: np.ndarray) -> dict:
    """The particles of the gauge and bend sections at the end of the run (cross-section pictures:
    the approach flow at the gauge, and the wave at beta)."""
    parts = {name: [] for name in ("snapshot_section", "snapshot_eta", "snapshot_zeta", "snapshot_u")}
    for k in np.flatnonzero(np.isin(kinds, ("gauge", "bend"))):
        p = probe.section_particles(state, int(k))
        parts["snapshot_section"].append(np.full(p["eta"].size, int(k)))
        parts["snapshot_eta"].append(p["eta"])
        parts["snapshot_zeta"].append(p["zeta"])
        parts["snapshot_u"].append(p["u"])
    return {name: np.concatenate(v) if v else np.zeros(0) for name, v in parts.items()}


def gauge_matching_record(config, facts) -> str:
    """JSON of how the buffer column was chosen (the controller's record, or why there was none)."""
    controller = facts.gauge_controller
    if controller is not None:
        return json.dumps(controller.record(), default=float)
    scene = config.scene
    if getattr(scene, "buffer_rows", 0):
        why = "off: buffer_rows set by hand"
    elif getattr(scene, "inflow_mode", "") == "preload":
        why = "off: a preloaded column cannot change; the column moves at the uniform-flow velocity V0"
    else:
        why = "off: scene.match_gauge = false; the column moves at the uniform-flow velocity V0"
    return json.dumps({"outcome": why, "matched": False, "particles_per_slice": facts.particles_per_buffer_slice})


class SnapshotWriter:
    """Writes a particle snapshot each ``output.vtk_interval`` of simulated time (a class, not
    a closure, so that a checkpoint can carry it and a resumed run continues its series)."""

    def __init__(self, config: RunConfig, run_path: Path):
        from .io.vtk import SnapshotSeries

        self.series = SnapshotSeries(run_path.parent / f"{run_path.stem}_vtk", "particles")
        self.interval = config.output.vtk_interval
        self.next_time = 0.0

    def __call__(self, s) -> None:
        if s.time + 1e-12 < self.next_time:
            return
        st = s.state
        n = st.n_active
        points = np.stack([st.x[:n], st.y[:n], st.z[:n]], axis=1)
        self.series.add(s.time, points, {"velocity": np.stack([st.vx[:n], st.vy[:n], st.vz[:n]], axis=1),
                                         "density": st.rho[:n], "kind": st.kind[:n].astype(np.int32)})
        self.next_time += self.interval
