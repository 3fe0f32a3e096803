"""sphflow bench --profile (each phase of a step) and --checkpoint FILE (a saved run's simulation)."""

import json
import pickle
import types

import pytest

from sphflow.api import build_simulation
from sphflow.cli import main
from sphflow.config import FluidConfig, NumericsConfig, RunConfig, TimeConfig, validate
from sphflow.scenes import DamBreakObstacle


def test_profile_lists_the_phases_of_a_step(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--dp", "0.05", "--steps", "3", "--settle", "0", "--profile", "--json", str(out)]) == 0
    fig = json.loads(out.read_text())
    phases = fig["phase_ns_per_particle_step"]
    assert {"pair loop", "integration", "sort: counting sort", "sort: reorder arrays"} <= set(phases)
    assert all(ns >= 0.0 for ns in phases.values())
    # the phases tile the steps, timed with the same clock as the figure
    assert sum(phases.values()) <= 1e9 / fig["particle_steps_per_s"] * (1 + 1e-9)
    assert "phases, ns per particle-step" in capsys.readouterr().out


def write_checkpoint_of_a_small_run(path):
    config = validate(RunConfig(scene=DamBreakObstacle(), fluid=FluidConfig(),
                                numerics=NumericsConfig(dp=0.05, alpha=0.1), time=TimeConfig(t_end=1.0)))
    sim, _ = build_simulation(config)
    for _ in range(3):
        sim.step()
    with open(path, "wb") as out:
        pickle.dump({"run_id": "r1", "format": 2}, out)
        pickle.dump(types.SimpleNamespace(sim=sim), out)
    return sim


def test_checkpoint_times_the_saved_simulation(tmp_path, capsys):
    path = tmp_path / "r1.checkpoint"
    sim = write_checkpoint_of_a_small_run(path)
    out = tmp_path / "bench.json"
    assert main(["bench", "--checkpoint", str(path), "--steps", "2", "--json", str(out)]) == 0
    fig = json.loads(out.read_text())
    assert fig["particles"] == sim.n_total and fig["steps"] == 2 and fig["settled_s"] == sim.time
    # particle-steps count active particles only; the memory is that of every slot
    assert fig["particle_steps_per_s"] == pytest.approx(fig["active_particles"] * 2 / fig["wall_time_s"], rel=0.01)
    assert fig["bytes_per_active_particle"] * fig["active_particles"] == pytest.approx(sim.nbytes(), rel=0.01)
    assert "r1" in fig["scene"] and fig["pair_interactions_per_s"] > 0


def test_checkpoint_is_refused_with_comparisons_and_when_missing(tmp_path, capsys):
    assert main(["bench", "--checkpoint", str(tmp_path / "none.checkpoint")]) == 2
    assert "no such file" in capsys.readouterr().err
    path = tmp_path / "r1.checkpoint"
    path.write_bytes(b"")
    assert main(["bench", "--checkpoint", str(path), "--compare"]) == 2
    assert "--checkpoint times one CPU simulation" in capsys.readouterr().err


def test_a_scene_with_reserved_slots_reports_active_particles_and_both_byte_figures():
    """A pipe bend's checkpoint holds slots for the inflow still to come (360k slots, 239k active
    at 4.5 mm): the figures must not call the slots particles."""
    from sphflow.checks.bench import format_figures

    fig = {"scene": "checkpoint x", "dp_m": 0.0045, "pair_loop": "symmetric", "copies": 1, "particles": 360_000,
           "active_particles": 240_000, "fluid_particles": 167_000, "steps": 40, "timed_from_s": 0.648,
           "settled_s": 0.648, "wall_time_s": 7.0, "particle_steps_per_s": 1.37e6, "pair_interactions_per_s": 5.6e7,
           "pairs_per_particle_per_evaluation": 21.3, "bytes_per_particle": 210.0, "bytes_per_active_particle": 315.0,
           "numba_threads": 2, "cpu_count": 2}
    text = format_figures(fig)
    assert "240000 active on average over the timed steps, in 360000 slots (167000 fluid)" in text
    assert "210 per slot, 315 per active particle" in text
    fig.update(active_particles=360_000)
    assert "particles                  360000 (167000 fluid)" in format_figures(fig)
