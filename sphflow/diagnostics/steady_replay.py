"""Replay a finished conduit run's steady-state detection with another window length or earliest stop.

Steadiness is a function of the probe record alone: the same signals (the surface elevations of
the gauge and bend sections and the gauge depth), the same tolerance, the same earliest stop and
the same restarts while the gauge match may still change the inflow
(sphflow.run.recorder.Recorder, with the watched sections and times of
sphflow.scenes.steady_watch). A run file keeps that record up to the run's stop, so the
detection can be run again on it with a window W' instead of the run's W, and the results
recomputed over the new steady window with the runner's own summary (:mod:`.summary`). With W' =
W the replay must give back the run's own steady_from, class, angles, xi and gauge depth
(tests/test_steady_replay.py); with W' < W it says when a run with the shorter window would have
stopped and what it would have reported. A window longer than the run's cannot be replayed past
the recorded stop.

What a replay leaves out: the gauge discharge of each sample is not in the run file, so the
achieved discharge and Froude number are not recomputed; the leak share uses the particles
that entered as counted from the inflow-discharge series (exact up to the rounding of each
sample's count).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np
import xarray as xr

from ..config import RunConfig
from ..hydraulics import flow_area
from ..scenes.steady_watch import steady_watch_of
from .steady import first_steady_sample
from .summary import WindowResults, window_results

#: The series window_results reads.
SERIES = ("time", "surface_elevation", "crown_wetted", "gauge_depth", "specific_energy", "dry_arc_dp",
          "leaked_particles", "inflow_discharge", "active_particles")
#: Series every replayed file must have (dry_arc_dp came later).
REQUIRED = tuple(name for name in SERIES if name != "dry_arc_dp")


@dataclass(frozen=True)
class ReplayedRun:
    window_s: float
    steady_from: float
    """Start of the steady window [s]; NaN if the record never became steady with this window."""
    stop: float
    """Simulated time at which the run would have stopped [s] (the record's end if never steady)."""
    flow_class: int
    beta_crown: float
    beta_invert: float
    xi: float
    gauge_depth_mean: float
    xi_std_error: float = math.nan
    """xi's batch-means standard error over the window (sphflow.diagnostics.loss)."""
    mean_surface: np.ndarray = field(default=None, compare=False, repr=False)
    """(section, side) mean surface elevation over the window [m], as the run file's
    mean_surface_elevation; NaN where dry or when never steady."""


def run_config(ds: xr.Dataset) -> RunConfig:
    from ..scenefile import config_from_mapping  # the scene registry imports the scenes

    return config_from_mapping(json.loads(ds.attrs["parameters"]), where=f"run {ds.attrs.get('run_id', '?')}")


def first_window_sample(time: np.ndarray, gauge_matching: dict, carry_time: float) -> int:
    """The earliest sample a steady window may start at: the last sample at which the gauge
    match could still change the inflow, or had changed it less than ``carry_time`` ago (the
    runner restarts the detector at each such sample)."""
    if not gauge_matching:
        return 0
    history = gauge_matching.get("history") or []
    decided = float(history[-1]["time_s"]) if history else 0.0
    last_change = float(gauge_matching.get("last_change_s", 0.0))
    held = (time < decided) | (time < last_change + carry_time)
    return int(np.flatnonzero(held)[-1]) if held.any() else 0


@dataclass
class _Record:
    """A run file's probe record with what the runner's detection and summary need."""

    config: RunConfig
    arrays: dict
    signals: np.ndarray
    kinds: np.ndarray
    gauge: int
    first: int
    min_samples: int
    mean_velocity: float
    h0: float
    failure: str
    theta: np.ndarray
    s: np.ndarray

    @classmethod
    def of(cls, ds: xr.Dataset, transits: float | None = None) -> "_Record":
        config = run_config(ds)
        t, scene = config.time, config.scene
        h0 = float(ds.attrs["h0"])
        mean_velocity = float(ds.attrs["prescribed_discharge"]) / flow_area(h0, scene.diameter)
        sections = scene.sections(config)
        kinds = np.array([sec.kind for sec in sections])
        watch = steady_watch_of(scene, config, scene.centreline, sections, mean_velocity)
        watched = watch.watched
        earliest_stop = watch.earliest_stop(t.min_time)
        if transits is not None and not watch.filled_to_outflow:
            earliest_stop = max(t.min_time, transits * watch.transit_time)
        missing = [name for name in REQUIRED if name not in ds.variables]
        if missing:
            raise ValueError(f"run {ds.attrs.get('run_id', '?')} has no {', '.join(missing)}: not a conduit run file")
        # files written before the dry-arc probe have no dry_arc_dp: their beta_invert is NaN
        arrays = {name: np.asarray(ds[name].values, dtype=np.float64) for name in SERIES if name in ds.variables}
        n = len(arrays["time"])
        signals = np.concatenate([arrays["surface_elevation"][:, watched, :].reshape(n, -1),
                                  arrays["gauge_depth"][:, None]], axis=1)
        matching = json.loads(ds.attrs.get("gauge_matching", "") or "{}") if scene.match_gauge else {}
        evidence = json.loads(ds.attrs.get("classification_evidence", "") or "{}")
        return cls(config, arrays, signals, kinds, int(np.flatnonzero(kinds == "gauge")[0]),
                   first_window_sample(arrays["time"], matching, watch.carry_time),
                   int(math.ceil(earliest_stop / t.output_interval)) + 1, mean_velocity, h0,
                   evidence.get("failure_reason", ""), np.asarray(ds["theta"].values, dtype=np.float64),
                   np.asarray(ds["s"].values, dtype=np.float64))

    def samples(self, window_s: float) -> int:
        return max(1, int(round(window_s / self.config.time.output_interval)))

    def steady_end(self, window: int) -> int | None:
        """Samples after which the runner's detection with ``window`` samples calls it steady."""
        t = self.config.time
        return first_steady_sample(self.signals, window, t.steady_tolerance_dp * self.config.numerics.dp,
                                   t.steady_noise_z, self.first, self.min_samples)

    def results(self, end: int, steady: slice | None, window: int):
        """window_results of the record cut at ``end`` samples (where the run would have stopped)."""
        config, dp = self.config, self.config.numerics.dp
        record = {name: values[:end] for name, values in self.arrays.items()}
        dt = np.diff(record["time"], prepend=0.0)
        inflow = np.nan_to_num(record["inflow_discharge"]) * dt / dp**3
        entered = int(round(record["active_particles"][0] + inflow.sum())) if end else 1
        return window_results(
            arrays=record, gauge_discharge=np.zeros(end), steady=steady, window=window, theta_deg=self.theta,
            section_kind=self.kinds, s=self.s, gauge=self.gauge, h0=self.h0, diameter=config.scene.diameter, dp=dp,
            t_end=config.time.t_end, invert_z=config.scene.centreline.invert_z, mean_velocity=self.mean_velocity,
            gravity=config.fluid.gravity, failure=self.failure,
            leaked=int(record["leaked_particles"][-1]) if end else 0, entered=max(entered, 1))


def _replayed(record: _Record, window_s: float, end: int, steady: slice | None, window: int) -> ReplayedRun:
    found = record.results(end, steady, window)
    time = record.arrays["time"]
    return ReplayedRun(window_s, float(time[steady.start]) if steady is not None else math.nan,
                       float(time[end - 1]) if end else math.nan, found.flow_class,
                       float(found.angles["beta_crown"]), float(found.angles["beta_invert"]), float(found.xi),
                       float(found.gauge_mean), float(found.xi_std_error), found.mean_surface)


def replay(ds: xr.Dataset, window_s: float, transits: float | None = None) -> ReplayedRun:
    """The run's results had its steady window been ``window_s`` long, and, with ``transits``,
    had the earliest stop been that many transits of the domain instead of
    TRANSITS_BEFORE_STEADY (sphflow.scenes.steady_watch; time.min_time still holds; a run
    filled to its outflow keeps its own rule). An earliest stop later than the run's own cannot
    be replayed past the recorded stop."""
    record = _Record.of(ds, transits)
    window = record.samples(window_s)
    k = record.steady_end(window)
    end = k if k is not None else len(record.arrays["time"])
    return _replayed(record, window_s, end, slice(k - 2 * window, k) if k is not None else None, window)


def window_halves(ds: xr.Dataset) -> tuple[ReplayedRun, ReplayedRun] | None:
    """The run's results over each of the two windows of its own steady window, averaged alone:
    how much a result moves from one window to the next, the noise a shorter window's answer is
    judged against. None when the run never became steady."""
    record = _Record.of(ds)
    window = record.samples(record.config.time.steady_window)
    k = record.steady_end(window)
    return None if k is None else _two_windows(record, window, k)


def _two_windows(record: _Record, window: int, end: int) -> tuple[ReplayedRun, ReplayedRun]:
    """The two windows of ``window`` samples that end at sample ``end``, each averaged alone, as
    the steady window of a run with half the window (2 x window/2 samples)."""
    half_s = record.config.time.steady_window / 2.0
    older = _replayed(record, half_s, end, slice(end - 2 * window, end - window), max(1, window // 2))
    newer = _replayed(record, half_s, end, slice(end - window, end), max(1, window // 2))
    return older, newer


def last_windows(ds: xr.Dataset) -> tuple[WindowResults, ReplayedRun, ReplayedRun]:
    """A run's results averaged over the last 2 x ``time.steady_window`` of its record, as if
    the detection had called that span steady, and each of its two windows averaged alone (their
    difference is the noise, as in :func:`window_halves`).

    For a run that never became steady this is an estimate of a flow that was still changing,
    to be reported as such (pipelines/compare_cases.py ``--unsteady-last``). For a run that did,
    it is the run's own result: a run stops at the end of its steady window.
    """
    record = _Record.of(ds)
    window = record.samples(record.config.time.steady_window)
    n = len(record.arrays["time"])
    if n < 2 * window:
        raise ValueError(f"run {ds.attrs.get('run_id', '?')} has {n} samples, fewer than the "
                         f"2 x {window} of two steady windows")
    return (record.results(n, slice(n - 2 * window, n), window), *_two_windows(record, window, n))
