"""sphflow bench --profile (each phase of a step) and --checkpoint FILE (a saved run's simulation)."""

import json
import pickle
import types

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
    assert "r1" in fig["scene"] and fig["pair_interactions_per_s"] > 0


def test_checkpoint_is_refused_with_comparisons_and_when_missing(tmp_path, capsys):
    assert main(["bench", "--checkpoint", str(tmp_path / "none.checkpoint")]) == 2
    assert "no such file" in capsys.readouterr().err
    path = tmp_path / "r1.checkpoint"
    path.write_bytes(b"")
    assert main(["bench", "--checkpoint", str(path), "--compare"]) == 2
    assert "--checkpoint times one CPU simulation" in capsys.readouterr().err
