"""``sphflow bench``: a fixed 3D scene and the speed and memory figures it prints.

The scene is the DualSPHysics dam break against a square column (sphflow.scenes.
dam_break_obstacle) at dp = 12.5 mm, h = dp, alpha = 0.1, run for a fixed number of steps
after a short warm-up that absorbs numba compilation.

Figures:
- particle-steps per second: active particles x steps / wall time;
- pair interactions per second: i-j evaluations within 2h, summed over both force
  evaluations of every step (each ordered pair counts once per evaluation). The symmetric
  pair loop evaluates a pair once for both particles and counts it as the two ordered
  contributions it yields, the same count the gather loop makes for the same pairs; the
  particle-steps per second are the loop-independent figure;
- bytes per particle: memory of all per-particle arrays plus the cell table, over particles.
"""

from __future__ import annotations

import json
import os
import platform
import time

import numba
import numpy as np

from .config import FluidConfig, NumericsConfig, RunConfig, TimeConfig, validate
from .scenes import DamBreakObstacle
from .sph.simulation import Simulation

DEFAULT_DP = 0.0125
DEFAULT_STEPS = 100
WARMUP_STEPS = 3


def run_benchmark(dp: float = DEFAULT_DP, steps: int = DEFAULT_STEPS, threads: int | None = None,
                  pair_loop: str = "symmetric") -> dict:
    """Build the scene, warm up, time ``steps`` steps and return the figures.

    ``pair_loop`` is the Simulation's ("symmetric" or the reference "gather"), so that both
    can be measured in one run on the same machine.
    """
    if not (dp > 0):
        raise ValueError(f"--dp = {dp!r} is out of range: allowed > 0 m")
    if steps < 1:
        raise ValueError(f"--steps = {steps!r} is out of range: allowed >= 1")
    if threads:
        numba.set_num_threads(threads)
    config = validate(RunConfig(
        scene=DamBreakObstacle(),
        fluid=FluidConfig(),
        numerics=NumericsConfig(dp=dp, alpha=0.1, coef_h=1.0),
        time=TimeConfig(t_end=10.0, output_interval=1.0),
    ))
    setup = config.scene.build(config)
    sim = Simulation(setup.state, setup.domain_lo, setup.domain_hi, setup.dims, config.fluid, config.numerics,
                     pair_loop=pair_loop)
    for _ in range(WARMUP_STEPS):
        sim.step()
    pairs_before, steps_before = sim.pair_interactions, sim.steps
    particle_steps = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        particle_steps += sim.state.n_active
        sim.step()
    wall = time.perf_counter() - t0
    pairs = sim.pair_interactions - pairs_before
    n = sim.state.n_total
    return {
        "scene": config.scene.name,
        "pair_loop": pair_loop,
        "dp_m": dp,
        "particles": n,
        "fluid_particles": int(setup.info["fluid_particles"]),
        "steps": sim.steps - steps_before,
        "simulated_time_s": sim.time,
        "wall_time_s": wall,
        "particle_steps_per_s": particle_steps / wall,
        "pair_interactions": int(pairs),
        "pair_interactions_per_s": pairs / wall,
        "pairs_per_particle_per_evaluation": pairs / (2.0 * particle_steps),
        "bytes_per_particle": sim.nbytes() / n,
        "numba_threads": numba.get_num_threads(),
        "cpu_count": os.cpu_count(),
        "machine": platform.machine(),
        "python": platform.python_version(),
        "numba": numba.__version__,
        "numpy": np.__version__,
    }


def format_figures(fig: dict) -> str:
    lines = [
        f"scene                      {fig['scene']} (dp = {fig['dp_m'] * 1000:g} mm, {fig['pair_loop']} pair loop)",
        f"particles                  {fig['particles']} ({fig['fluid_particles']} fluid)",
        f"steps                      {fig['steps']} (simulated {fig['simulated_time_s']:.4g} s incl. warm-up)",
        f"wall time                  {fig['wall_time_s']:.3f} s",
        f"particle-steps per second  {fig['particle_steps_per_s']:.4g}",
        f"pair interactions per s    {fig['pair_interactions_per_s']:.4g} "
        f"({fig['pairs_per_particle_per_evaluation']:.1f} per particle per evaluation)",
        f"bytes per particle         {fig['bytes_per_particle']:.0f}",
        f"numba threads              {fig['numba_threads']} (of {fig['cpu_count']} CPUs)",
    ]
    return "\n".join(lines)


def main(dp: float, steps: int, json_path: str | None, threads: int | None,
         pair_loop: str = "symmetric", compare: bool = False) -> dict | list[dict]:
    """Print the figures; with ``compare``, of both pair loops one after the other in this run."""
    loops = Simulation.PAIR_LOOPS if compare else (pair_loop,)
    figures = []
    for loop in loops:
        fig = run_benchmark(dp=dp, steps=steps, threads=threads, pair_loop=loop)
        print(format_figures(fig))
        figures.append(fig)
    if compare:
        base = {f["pair_loop"]: f["particle_steps_per_s"] for f in figures}
        print(f"symmetric / gather speed  {base['symmetric'] / base['gather']:.2f}x")
    result = figures if compare else figures[0]
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(result, fh, indent=2)
    return result
