"""What a study's runs will cost, before any of them runs: particles, steps, particle-steps.

A run's cost is close to its particle-steps times this machine's cost per particle-step
(``sphflow bench`` and docs/performance.md). Both factors are estimated here:

- particles: counted from the scene's geometry alone, without building it
  (sphflow.scenes.estimate; the count sphflow.memory checks the machine's memory with), so
  that a dry run of a study too fine for the machine never lays out its particles. A conduit
  counts its walls and buffer, and fluid filling the whole reach at h0, as it does once the
  flow has developed (it starts with the upstream reach only); the 2D inflow channel likewise,
  filled at the column depth; other scenes count what they start with, less the inflow's
  parked pool;
- steps to t_end: t_end / dt with the sound-speed and viscous criterion of the time step,
  dt = C h / (c0 + V), V the scene's bound on the flow speed (sphflow.sph.integrator.time_step
  takes the largest local c + |mu|; compressed fluid at walls raises c above c0). A run that
  becomes steady stops before t_end, so this is an estimate, not a bound;
- memory: sphflow.memory.estimate_memory of the same count;
- the speed: total particle-steps over total wall time of the finished run files under the
  results folder, i.e. what this machine achieved with the executor the user chose then.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ..config import RunConfig
from ..memory import estimate_memory
from ..scenes.estimate import particle_count


@dataclass(frozen=True)
class RunCost:
    particles: int
    steps: int
    """Steps to t_end at dt = C h / (c0 + V)."""
    memory_bytes: float = math.nan
    """Memory the run needs (sphflow.memory.estimate_memory)."""

    @property
    def particle_steps(self) -> float:
        return float(self.particles) * self.steps


def estimate_run(config: RunConfig) -> RunCost:
    """Particles and steps of one run, from its configuration alone (nothing is built)."""
    developed = particle_count(config).developed
    if not math.isfinite(developed):
        raise ValueError(f"numerics.dp = {config.numerics.dp!r} m: more particles than a float can count")
    particles = int(round(developed))
    n = config.numerics
    dt = n.courant * n.h / (config.fluid.sound_speed + config.scene.max_flow_speed(config))
    return RunCost(particles, int(math.ceil(config.time.t_end / dt)), estimate_memory(config).bytes)


@dataclass(frozen=True)
class MeasuredSpeed:
    particle_steps_per_s: float
    runs: int


def measured_speed(results: Path) -> MeasuredSpeed | None:
    """Particle-steps per second of the finished runs under ``results`` (None if there are none).

    A run reused by several studies is in each of their folders; it counts once.
    """
    from ..io.runfile import read_summary

    total_steps, total_wall, runs = 0.0, 0.0, 0
    seen = set()
    for path in sorted(Path(results).glob("*/runs/*.nc")):
        if path.name in seen:
            continue
        try:
            summary = read_summary(path)
        except (OSError, ValueError):  # a file that cannot be read times nothing
            continue
        if not summary.complete:
            continue
        seen.add(path.name)
        steps, wall = summary.costs["particle_steps"], summary.costs["wall_time_s"]
        if steps > 0 and wall > 0:
            total_steps, total_wall, runs = total_steps + steps, total_wall + wall, runs + 1
    return MeasuredSpeed(total_steps / total_wall, runs) if runs else None


def format_count(value: float) -> str:
    for scale, suffix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if value >= scale:
            return f"{value / scale:.3g}{suffix}"
    return f"{value:.0f}"


def cost_line(costs: list[RunCost], speed: MeasuredSpeed | None, results: Path) -> str:
    """One sentence on the cost of ``costs`` (the runs a sweep would compute)."""
    if not costs:
        return "nothing to compute"
    total = sum(c.particle_steps for c in costs)
    text = (f"{len(costs)} run(s) to compute, about {format_count(total)} particle-steps "
            f"(steps to t_end at dt = C h / (c0 + V); runs that become steady stop earlier)")
    if speed is None:
        return text + f"; no finished runs under {results} to time them by (sphflow bench measures this machine)"
    hours = total / speed.particle_steps_per_s / 3600.0
    return (text + f"; at the {format_count(speed.particle_steps_per_s)} particle-steps/s of the {speed.runs} "
                   f"finished run(s) under {results}, about {hours:.2g} h of run time")


__all__ = ["RunCost", "estimate_run", "MeasuredSpeed", "measured_speed", "cost_line", "format_count"]
