"""``sphflow bench``: a fixed 3D scene and the speed and memory figures it prints.

The scene is the DualSPHysics dam break against a square column (sphflow.scenes.
dam_break_obstacle) at dp = 12.5 mm, h = dp, alpha = 0.1. It is first run for ``settle``
simulated seconds (default 0.2 s: the surge has crossed the tank and hit the column), and only
then timed for a fixed number of steps. Timing the lattice the scene starts on flatters the
figures: there every neighbour search follows the same pattern and the CPU predicts all its
branches; in a developed flow it cannot (docs/performance.md has the two measured side by side).

Figures:
- particle-steps per second: active particles x steps / wall time;
- pair interactions per second: i-j evaluations within 2h, summed over both force
  evaluations of every step (each ordered pair counts once per evaluation). The symmetric
  pair loop evaluates a pair once for both particles and counts it as the two ordered
  contributions it yields, the same count the gather loop makes for the same pairs; the
  particle-steps per second are the loop-independent figure;
- bytes per particle: memory of all per-particle arrays plus the cell table, over particles.

Comparisons run in one process and alternate: each scene is settled once, then the timed
blocks take turns (A, B, A, B, ...), so that a change in the machine's load falls on both.

``--compare`` times the symmetric pair loop against the reference gather loop on the same
settled flow. ``--backend cuda`` runs the scene on the GPU (numerics.backend, sphflow.sph.
cuda_backend) and adds the device's name; the bytes per particle are then those on the device.
``--compare-backends`` times the CPU (symmetric loop) against the CUDA backend on the same scene,
each settled on its own backend, alternating as above. ``--scaling K`` checks that the cost per step grows linearly with the problem:
K copies of the scene one after another, each in its own tank (DamBreakObstacle.copies), against
the scene itself. The copies have exactly K times the particles of every kind and the same
neighbours per particle, so the time per step should be K times the scene's; the ratio of
the two over K is the code's own growth (memory traffic, caches, sort, thread balance).
Refining dp instead would change the mix of fluid, surface and wall particles, and widening
the tank (what this benchmark did before) leaves its two side walls as they are.

``--profile`` adds a breakdown of the step into its phases (sort, pair loop, integration, open
boundaries, ...; Simulation.phase_seconds), in ns per particle-step, to every timed block: the
CPUs of the development VM expose no hardware counters to ``perf stat``, so this is where the
time of a step is found. ``--checkpoint FILE`` times the simulation a run's checkpoint holds
(sphflow.io.checkpoint; e.g. a developed pipe-bend flow) instead of the bench scene, from the
state it was saved in; with --compare, --scaling or --compare-backends it is refused.
"""

from __future__ import annotations

import json
import os
import pickle
import platform
import time
from pathlib import Path

import numba
import numpy as np

from ..config import BACKENDS, FluidConfig, NumericsConfig, RunConfig, TimeConfig, check_backend, validate
from ..memory import check_memory
from ..scenes import DamBreakObstacle
from ..sph.backend import new_simulation
from ..sph.simulation import Simulation

DEFAULT_DP = 0.0125
DEFAULT_STEPS = 100
WARMUP_STEPS = 3


#: The linear-scaling target: K times the particles cost at most this much more than K times
#: the time per step (issue: 8x the particles for at most 9x the time).
SCALING_ALLOWANCE = 9.0 / 8.0


DEFAULT_SETTLE_S = 0.2
#: Timed blocks per scene in a comparison; each block is ``steps`` steps.
ALTERNATIONS = 2


def check_arguments(dp: float, steps: int, settle: float, scaling: int = 0, compare: bool = False,
                    alternations: int = ALTERNATIONS, json_path: str | None = None,
                    threads: int | None = None, backend: str = "cpu", compare_backends: bool = False) -> None:
    """Every bad argument is an error before anything is built, and so is a --json file that
    could not be written afterwards (the figures would be lost with the time spent on them)."""
    if isinstance(alternations, bool) or not isinstance(alternations, int) or alternations < 1:
        raise ValueError(f"--alternations = {alternations!r} is out of range: allowed an integer >= 1")
    if not (dp > 0):
        raise ValueError(f"--dp = {dp!r} is out of range: allowed > 0 m")
    if steps < 1:
        raise ValueError(f"--steps = {steps!r} is out of range: allowed >= 1")
    if not (settle >= 0):
        raise ValueError(f"--settle = {settle!r} is out of range: allowed >= 0 s")
    if scaling and (isinstance(scaling, bool) or not isinstance(scaling, int) or scaling < 2):
        raise ValueError(f"--scaling = {scaling!r} is out of range: allowed an integer >= 2 copies (or 0 = off)")
    if scaling and compare:
        raise ValueError("--scaling and --compare are out of range together: allowed one of them")
    if compare_backends and (scaling or compare):
        raise ValueError(f"--compare-backends and --{'scaling' if scaling else 'compare'} are out of range together: "
                         f"allowed one of them")
    if backend not in BACKENDS:
        raise ValueError(f"--backend = {backend!r} is out of range: allowed {' or '.join(BACKENDS)}")
    if compare_backends and backend != "cpu":
        raise ValueError("--compare-backends times both backends: leave --backend out")
    check_backend(bench_config(dp, backend="cuda" if compare_backends else backend).numerics)
    if threads is not None:
        most = numba.config.NUMBA_NUM_THREADS
        if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= most:
            raise ValueError(f"--threads = {threads!r} is out of range: allowed 1..{most} "
                             f"(numba.config.NUMBA_NUM_THREADS, set by the environment variable NUMBA_NUM_THREADS)")
    if json_path:
        _check_json_path(json_path)
    copies = [1, scaling] if scaling else [1, 1] if compare or compare_backends else [1]
    check_memory(bench_config(dp, sum(copies)), "sphflow bench", parameter="--dp")


def _check_json_path(path: str) -> None:
    target = Path(path)
    if target.is_dir():
        raise ValueError(f"--json {path} is a folder: give a file name, e.g. {target / 'bench.json'}")
    folder = target.parent
    if not folder.is_dir():
        raise ValueError(f"--json {path}: folder {folder} does not exist; create it first, or the figures "
                         f"would be lost after the benchmark")
    if not os.access(folder, os.W_OK | os.X_OK) or (target.exists() and not os.access(target, os.W_OK)):
        raise ValueError(f"--json {path} cannot be written (no permission in {folder})")


def bench_config(dp: float, copies: int = 1, backend: str = "cpu") -> RunConfig:
    """The benchmark's run configuration (``copies`` tanks of the scene), validated."""
    return validate(RunConfig(
        scene=DamBreakObstacle(copies=copies),
        fluid=FluidConfig(),
        numerics=NumericsConfig(dp=dp, alpha=0.1, coef_h=1.0, backend=backend),
        time=TimeConfig(t_end=10.0, output_interval=1.0),
    ))


def settled_simulation(dp: float, settle: float, pair_loop: str = "symmetric",
                       copies: int = 1, backend: str = "cpu") -> tuple[Simulation, dict]:
    """The bench scene (``copies`` tanks of it) built and run to ``settle`` s (at least
    WARMUP_STEPS, which absorb compilation), and what the figures say about the scene."""
    config = bench_config(dp, copies, backend)
    setup = config.scene.build(config)
    sim = new_simulation(setup.state, setup.domain_lo, setup.domain_hi, setup.dims, config.fluid, config.numerics,
                         pair_loop=pair_loop)
    while sim.steps < WARMUP_STEPS or sim.time < settle:
        sim.step()
    scene_info = {"scene": config.scene.name, "dp_m": dp, "copies": int(copies),
                  "fluid_particles": int(setup.facts.fluid_particles), "settled_s": sim.time}
    return sim, scene_info


class _Missing:
    """Stands in for a class a checkpoint names that this version of the package lacks."""

    def __init__(self, *args, **kwargs):
        pass

    def __setstate__(self, state):
        self.__dict__["_state"] = state


class _LenientUnpickler(pickle.Unpickler):
    """An unpickler that replaces classes it cannot import by :class:`_Missing` stand-ins, so
    that the simulation of a checkpoint written by an older version (whose run state lived in
    modules since renamed) still loads; the bench needs only the simulation."""

    def find_class(self, module, name):
        try:
            return super().find_class(module, name)
        except (ImportError, AttributeError):
            return type(name, (_Missing,), {})


def checkpoint_simulation(path) -> tuple[Simulation, dict]:
    """The simulation held by the checkpoint at ``path`` and what the figures say about it.

    The header's version and source digest are not checked (the bench times today's kernels on
    the saved particles). A pickle runs code when loaded: give only checkpoints you wrote.
    """
    with open(path, "rb") as src:
        header = pickle.load(src)
        payload = _LenientUnpickler(src).load()
    sim = payload.sim if hasattr(payload, "sim") else payload.__dict__.get("_state", {}).get("sim")
    if not isinstance(sim, Simulation):
        raise ValueError(f"--checkpoint {path} holds no simulation")
    s = sim.state
    fluid = int(np.count_nonzero(s.kind[: s.n_active] == 0))
    info = {"scene": f"checkpoint {Path(path).name} (run {header.get('run_id', '?')})", "dp_m": sim.numerics.dp,
            "copies": 1, "fluid_particles": fluid, "settled_s": sim.time}
    return sim, info


def time_steps(settled: tuple[Simulation, dict], steps: int, profile: bool = False) -> dict:
    """Time ``steps`` steps of a settled simulation and return the figures; with ``profile``,
    also the wall time of each phase of a step in ns per particle-step."""
    sim, scene_info = settled
    pairs_before, steps_before, timed_from = sim.pair_interactions, sim.steps, sim.time
    particle_steps = 0
    if profile:
        sim.phase_seconds = {}
    t0 = time.perf_counter()
    for _ in range(steps):
        particle_steps += sim.n_active  # (no copy off the device)
        sim.step()
    wall = time.perf_counter() - t0
    phases = sim.phase_seconds
    sim.phase_seconds = None
    pairs = sim.pair_interactions - pairs_before
    n = sim.n_total
    active = round(particle_steps / steps) if steps else n  # mean over the timed steps
    return {
        **scene_info,
        "backend": sim.backend,
        "device": _device(sim),
        "pair_loop": sim.pair_loop,
        "particles": n,
        "active_particles": active,
        "steps": sim.steps - steps_before,
        "timed_from_s": timed_from,
        "simulated_time_s": sim.time,
        "wall_time_s": wall,
        "seconds_per_step": wall / (sim.steps - steps_before),
        "particle_steps_per_s": particle_steps / wall,
        "pair_interactions": int(pairs),
        "pair_interactions_per_s": pairs / wall,
        "pairs_per_particle_per_evaluation": pairs / (2.0 * particle_steps),
        "bytes_per_particle": sim.nbytes() / n,
        "bytes_per_active_particle": sim.nbytes() / max(active, 1),
        **({"phase_ns_per_particle_step": {k: 1e9 * v / particle_steps for k, v in phases.items()}}
           if phases is not None else {}),
        "numba_threads": numba.get_num_threads(),
        "cpu_count": os.cpu_count(),
        "machine": platform.machine(),
        "python": platform.python_version(),
        "numba": numba.__version__,
        "numpy": np.__version__,
    }


def alternate(sims: list, steps: int, alternations: int = ALTERNATIONS, profile: bool = False) -> list[list[dict]]:
    """Timed blocks of each settled simulation in turn; figures[k][a] is sim k's block a."""
    figures = [[] for _ in sims]
    for _ in range(alternations):
        for k, settled in enumerate(sims):
            figures[k].append(time_steps(settled, steps, profile))
    return figures


def _reserves_slots(fig: dict) -> bool:
    """A scene with inflow holds slots for particles still to enter (a pipe bend's checkpoint)."""
    return fig.get("active_particles", fig["particles"]) != fig["particles"]


def _particles_line(fig: dict) -> str:
    if _reserves_slots(fig):
        return (f"{fig['active_particles']} active on average over the timed steps, in {fig['particles']} slots "
                f"({fig['fluid_particles']} fluid)")
    return f"{fig['particles']} ({fig['fluid_particles']} fluid)"


def _bytes_line(fig: dict) -> str:
    if _reserves_slots(fig):
        return f"{fig['bytes_per_particle']:.0f} per slot, {fig['bytes_per_active_particle']:.0f} per active particle"
    return f"{fig['bytes_per_particle']:.0f}"


def format_figures(fig: dict) -> str:
    lines = [
        f"scene                      {fig['scene']} (dp = {fig['dp_m'] * 1000:g} mm, {fig['pair_loop']} pair loop"
        + (f", {fig['backend']} backend" if fig.get("backend", "cpu") != "cpu" else "")
        + (f", {fig['copies']} copies one after another)" if fig["copies"] != 1 else ")"),
        f"particles                  {_particles_line(fig)}",
        f"steps                      {fig['steps']} timed from t = {fig['timed_from_s']:.3g} s "
        f"(settled to {fig['settled_s']:.3g} s)",
        f"wall time                  {fig['wall_time_s']:.3f} s",
        f"particle-steps per second  {fig['particle_steps_per_s']:.4g}",
        f"pair interactions per s    {fig['pair_interactions_per_s']:.4g} "
        f"({fig['pairs_per_particle_per_evaluation']:.1f} per particle per evaluation)",
        f"bytes per particle         {_bytes_line(fig)}"
        + (" on the device" if fig.get("backend", "cpu") != "cpu" else ""),
        f"numba threads              {fig['numba_threads']} (of {fig['cpu_count']} CPUs)",
    ]
    if fig.get("backend", "cpu") != "cpu":
        lines.append(f"device                     {fig['device']}")
    phases = fig.get("phase_ns_per_particle_step")
    if phases:
        total = 1e9 / fig["particle_steps_per_s"]
        lines.append(f"phases, ns per particle-step (step {total:.1f}):")
        for name, ns in sorted(phases.items(), key=lambda item: -item[1]):
            lines.append(f"  {name:<32} {ns:7.1f}  {100 * ns / total:4.1f}%")
    return "\n".join(lines)


def scaling_figures(base: list[dict], copies: list[dict]) -> dict:
    """Ratios of the K copies' cost to the scene's: one per alternation, and of the best blocks.

    The copies have exactly K times the particles and (to within the copies' round-off
    divergence) K times the pair interactions, so time per step / K is the code's own growth.
    The best-block ratio (fastest block of each) is the least disturbed by a noisy machine.
    """
    k = copies[0]["copies"]
    particle_ratio = copies[0]["particles"] / base[0]["particles"]
    time_ratios = [c["seconds_per_step"] / b["seconds_per_step"] for b, c in zip(base, copies)]
    pair_ratios = [(c["pair_interactions"] / c["steps"]) / (b["pair_interactions"] / b["steps"])
                   for b, c in zip(base, copies)]
    best = min(c["seconds_per_step"] for c in copies) / min(b["seconds_per_step"] for b in base)
    cost = [t / particle_ratio for t in time_ratios]
    return {
        "copies": k,
        "particle_ratio": particle_ratio,
        "pair_interactions_per_step_ratios": pair_ratios,
        "time_per_step_ratios": time_ratios,
        "cost_per_particle_step_ratios": cost,
        "cost_per_particle_step_median": float(np.median(cost)),
        "cost_per_particle_step_best_blocks": best / particle_ratio,
        "allowed_cost_ratio": SCALING_ALLOWANCE,
    }


def format_scaling(fig: dict) -> str:
    def listed(key, fmt):
        return ", ".join(format(v, fmt) for v in fig[key])

    allowed = fig["allowed_cost_ratio"]

    def verdict(value):
        return "within" if value <= allowed else "over"

    median, best = fig["cost_per_particle_step_median"], fig["cost_per_particle_step_best_blocks"]
    return "\n".join([
        f"scaling ({fig['copies']} copies of the scene one after another, each in its own tank; one figure per alternation)",
        f"  particles                  {fig['particle_ratio']:.3f}x",
        f"  pair interactions / step   {listed('pair_interactions_per_step_ratios', '.3f')}x",
        f"  time per step              {listed('time_per_step_ratios', '.2f')}x",
        f"  cost per particle-step     {listed('cost_per_particle_step_ratios', '.3f')}",
        f"    median                   {median:.3f} ({verdict(median)} the linear target <= {allowed:.3f})",
        f"    fastest blocks           {best:.3f} ({verdict(best)} the linear target <= {allowed:.3f})",
    ])


def main(dp: float, steps: int, json_path: str | None, threads: int | None,
         pair_loop: str = "symmetric", compare: bool = False, scaling: int = 0,
         settle: float = DEFAULT_SETTLE_S, alternations: int = ALTERNATIONS, backend: str = "cpu",
         compare_backends: bool = False, profile: bool = False, checkpoint: str | None = None) -> dict | list[dict]:
    """Print the figures; with ``compare``, of both pair loops; with ``scaling`` K, of the scene
    and K copies of it one after another; with ``compare_backends``, of the CPU and the CUDA
    backend. Comparisons alternate timed blocks of settled scenes. ``profile`` adds each
    phase's share of a step; ``checkpoint`` times the simulation of that checkpoint file."""
    check_arguments(dp, steps, settle, scaling, compare, alternations, json_path, threads, backend, compare_backends)
    if checkpoint is not None:
        if compare or scaling or compare_backends or backend != "cpu":
            raise ValueError("--checkpoint times one CPU simulation: leave out --compare, --scaling, "
                             "--compare-backends and --backend")
        if not Path(checkpoint).is_file():
            raise ValueError(f"--checkpoint {checkpoint}: no such file")
    if threads:
        numba.set_num_threads(threads)
    if checkpoint is not None:
        sim, info = checkpoint_simulation(checkpoint)
        for _ in range(WARMUP_STEPS):  # compilation, off the clock
            sim.step()
        fig = time_steps((sim, info), steps, profile)
        print(format_figures(fig))
        _write_json(json_path, fig)
        return fig
    if compare:
        sims = [settled_simulation(dp, settle, loop, backend=backend) for loop in Simulation.PAIR_LOOPS]
    elif compare_backends:
        sims = [settled_simulation(dp, settle, pair_loop, backend=b) for b in BACKENDS]
    elif scaling:
        sims = [settled_simulation(dp, settle, pair_loop, copies, backend) for copies in (1, scaling)]
    else:
        fig = time_steps(settled_simulation(dp, settle, pair_loop, backend=backend), steps, profile)
        print(format_figures(fig))
        _write_json(json_path, fig)
        return fig
    blocks = alternate(sims, steps, alternations, profile)
    chronological = [fig for turn in zip(*blocks) for fig in turn]
    for fig in chronological:
        print(format_figures(fig))
    if compare:
        speed = {b[0]["pair_loop"]: np.median([f["particle_steps_per_s"] for f in b]) for b in blocks}
        print(f"symmetric / gather speed  {speed['symmetric'] / speed['gather']:.2f}x (median of {alternations} blocks each)")
        result = chronological
    elif compare_backends:
        speed = {b[0]["backend"]: np.median([f["particle_steps_per_s"] for f in b]) for b in blocks}
        print(f"cuda / cpu speed          {speed['cuda'] / speed['cpu']:.2f}x (median of {alternations} blocks each; "
              f"device {blocks[1][0]['device']})")
        result = chronological
    else:
        summary = scaling_figures(*blocks)
        print(format_scaling(summary))
        result = {"runs": chronological, "scaling": summary}
    _write_json(json_path, result)
    return result


def _device(sim) -> str:
    """The GPU's name for the CUDA backend, "cpu" otherwise."""
    if sim.backend != "cuda":
        return "cpu"
    from ..sph.cuda_backend import device_name

    return device_name()


def _write_json(path: str | None, result) -> None:
    if path:
        with open(path, "w") as fh:
            json.dump(result, fh, indent=2)
