"""The 2D inflow run kind: the reference paper's inflow test (section 1, Fig. 5) run as a study's run.

How delta_z changes bouncing at the inflow. A buffer column (0.05 m deep, 2 m/s) enters over
a bottom of dynamic boundary particles at delta_z = buffer_offset_dp * dp above the first wall
layer. Measured, once the front has left
the channel (t >= ``settle_time``):

- bouncing: the mean number of fluid particles moving upward faster than BOUNCE_SPEED_SHARE of
  the inflow velocity. Steady flow over a flat bed has no upward motion, so these are particles
  thrown off the wall (the reference paper's Fig. 5 a1-a3);
- the depth at 1/4, 1/2 and 3/4 of the channel (colour function, as the conduit gauge);
- the smallest distance from fluid to the first wall layer, in dp (the reference paper reports the fluid
  kept about 2 dp away from the boundary particles in every case).

:func:`simulate_inflow` runs a channel_2d configuration and measures it; :func:`run_inflow_one`
is one run of a study end to end: simulate, measure, write the run file (the ``inflow_2d``
kind, sphflow.io.inflow_runfile). :func:`sphflow.run.run_one` hands a channel_2d
configuration here, so a study of the inflow test (studies/inflow_2d.toml) is swept, resumed
and aggregated like any other study. These runs take minutes, so they write no checkpoint: a
run that is stopped starts again from t = 0, and its file is written atomically at the end, so
a stopped run leaves no file. A numerical failure is a result: the file is written with
``numerically_failed = 1`` and the reason. ``sphflow check inflow_2d`` (sphflow.checks.inflow_2d)
runs the same measurement on the test's three fixed channels.
"""

from __future__ import annotations

import json
import math
import sys
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np

from ..api import build_simulation
from ..config import RunConfig, run_id, to_dict, validate
from ..diagnostics.sections import colour_profile
from ..io.inflow_runfile import build_inflow_dataset
from ..io.runfile import write_run_file
from ..io.runlog import RunLog
from ..scenes.channel_2d import Channel2D
from ..sph.kernels import kernel_sigma
from ..sph.simulation import NumericalFailure
from ..sph.state import FLUID, GONE

#: A fluid particle moving upward faster than this share of the inflow velocity counts as bouncing.
BOUNCE_SPEED_SHARE = 0.1


@dataclass
class InflowResult:
    offset_dp: float
    dp: float
    column_depth: float
    times: np.ndarray
    bouncing: np.ndarray
    depths: np.ndarray  # (samples, 3)
    min_gap_dp: np.ndarray
    snapshot: dict = field(default_factory=dict)
    wall_seconds: float = 0.0
    settle_time: float = 0.0
    probe_x: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """x of the depth probes [m] (1/4, 1/2 and 3/4 of the channel)."""
    steps: int = 0
    particle_steps: int = 0
    particles: int = 0
    """Particles of the run: fluid, buffer and walls at the end (not the spare slots)."""
    failure: str = ""
    """Why the run stopped early on a numerical failure ('' when it reached t_end)."""
    early_snapshot: dict = field(default_factory=dict)
    """The particles when the front is half-way down the channel (the paper's Fig. 5 a1-a3), same keys
    as ``snapshot`` (which is the end, Fig. 5 b1-b3); empty if the run stopped before."""

    def settled(self) -> np.ndarray:
        return self.times >= self.settle_time

    @property
    def mean_bouncing(self) -> float:
        return float(np.mean(self.bouncing[self.settled()]))

    @property
    def mean_depths(self) -> np.ndarray:
        return np.nanmean(self.depths[self.settled()], axis=0)

    @property
    def smallest_gap_dp(self) -> float:
        """Smallest fluid-to-first-wall-layer distance once settled [dp]."""
        gaps = self.min_gap_dp[self.settled()]
        return float(np.nanmin(gaps)) if np.isfinite(gaps).any() else float("nan")


def simulate_inflow(config: RunConfig, stop=None) -> InflowResult:
    """Run a channel_2d configuration to its t_end, sampling every output interval.

    ``stop(sim) -> bool`` is called after every step (progress, signals) as in
    :meth:`sphflow.sph.simulation.Simulation.run`. A numerical failure ends the run early: the
    result holds the samples up to it and the reason in ``failure``.
    """
    scene = config.scene
    if not isinstance(scene, Channel2D):
        raise ValueError(f"scene.name = {scene.name!r}: the inflow test needs a channel_2d scene")
    dp, length, t_end = config.numerics.dp, scene.length, config.time.t_end
    sample_interval = config.time.output_interval
    offset_dp = scene.buffer_offset_dp
    sim, setup = build_simulation(config)
    h = sim.h
    sigma = kernel_sigma(h, 2)
    levels = np.arange(0.0, 2.0 * scene.column_depth, dp / 8.0)
    probes_x = np.array([0.25, 0.5, 0.75]) * length
    rows: list[tuple] = []
    speed = BOUNCE_SPEED_SHARE * scene.velocity
    early: dict = {}

    def sample(s) -> None:
        st = s.state
        n = st.n_active
        if not early and s.time >= scene.early_time():
            early.update(_particles(st, offset_dp, s.time))
        m = st.kind[:n] == FLUID
        x, z, vz = st.x[:n][m], st.z[:n][m], st.vz[:n][m]
        volume = st.mass[:n][m] / st.rho[:n][m]
        depths = []
        for xp in probes_x:
            c = colour_profile(x, np.zeros_like(x), z, volume, xp, 0.0, levels, h, sigma)
            wet = np.flatnonzero(c >= 0.5)
            depths.append(levels[wet[-1]] if len(wet) else np.nan)
        gap = (z.min() - setup.facts.first_wall_layer_z) / dp if len(z) else np.nan
        rows.append((s.time, np.count_nonzero(vz > speed), depths, gap))

    failure = ""
    try:
        sim.run(t_end, sample=sample, sample_interval=sample_interval, stop=stop)
    except (NumericalFailure, FloatingPointError, ZeroDivisionError) as err:
        failure = f"{type(err).__name__}: {err}"
    st = sim.state
    n = st.n_active
    result = InflowResult(
        offset_dp=offset_dp, dp=dp, column_depth=scene.column_depth,
        times=np.array([r[0] for r in rows]), bouncing=np.array([r[1] for r in rows], dtype=float),
        depths=np.array([r[2] for r in rows]), min_gap_dp=np.array([r[3] for r in rows]),
        snapshot=_particles(st, offset_dp, sim.time), early_snapshot=early,
        wall_seconds=sim.wall_seconds,
        settle_time=scene.settle_time(),
        probe_x=probes_x, steps=sim.steps, particle_steps=sim.particle_steps,
        particles=int(np.count_nonzero(st.kind[:n] != GONE)), failure=failure,
    )
    return result


def _particles(st, offset_dp: float, time: float) -> dict:
    n = st.n_active
    return {"x": st.x[:n].copy(), "z": st.z[:n].copy(), "kind": st.kind[:n].copy(),
            "delta_z_over_dp": offset_dp, "time": time}


def run_inflow_one(config: RunConfig, run_path, log_path=None, reference_profile=None, progress: bool = False,
                   allow_unsafe=(), gauge_cache=None, checkpoint_every: float = 0.0, resume: bool = True) -> str:
    """Run a channel_2d ``config``, write its run file at ``run_path``; returns "stable" or
    "unstable" (a numerical failure). The keywords after ``log_path`` are those of run_one;
    a channel has no reference profile, gauge cache or checkpoint, so they are accepted and
    not used."""
    validate(config, allow_unsafe=allow_unsafe)
    run_path = Path(run_path)
    rid = run_id(config)
    log = RunLog(log_path) if log_path is not None else None
    t_end = config.time.t_end
    scene = config.scene
    if log:
        log.write(f"run {rid} started: 2D inflow test, dp = {config.numerics.dp} m, delta_z = "
                  f"{scene.buffer_offset_dp:g} dp, t_end = {t_end} s, {numba.get_num_threads()} numba threads")

    def stop(sim) -> bool:
        if log:
            log.update(sim, t_end)
        return False

    started = _time.perf_counter()
    result = simulate_inflow(config, stop=stop)
    wall = _time.perf_counter() - started
    attrs = {
        "run_id": rid, "parameters": to_dict(config), "status": "complete", "wall_time_s": wall,
        "steps": result.steps, "particles": result.particles, "particle_steps": result.particle_steps,
        "simulated_time_s": float(result.snapshot.get("time", math.nan)),
        "title": f"sphflow run {rid}: 2D inflow test (channel_2d)",
        "bounce_speed_m_s": BOUNCE_SPEED_SHARE * scene.velocity,
        "allow_unsafe": json.dumps(list(allow_unsafe)),
    }
    ds = build_inflow_dataset(result, attrs, failure=result.failure)
    write_run_file(ds, run_path)
    outcome = "unstable" if result.failure else "stable"
    if log:
        summary = {"run_id": rid, "wall_time_s": wall, "steps": result.steps, "simulated_time_s":
                   attrs["simulated_time_s"], "failure_reason": result.failure,
                   **{name: float(ds[name]) for name in ("mean_bouncing", "smallest_gap_dp", "depth_mid")}}
        log.finish(summary, outcome)
    if progress:
        print(f"sphflow: inflow run {rid}: {float(ds['mean_bouncing']):.1f} particles bouncing", file=sys.stderr)
    return outcome


__all__ = ["BOUNCE_SPEED_SHARE", "InflowResult", "simulate_inflow", "run_inflow_one"]
