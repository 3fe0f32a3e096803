"""The command line as a user runs it: bench figures, check outputs, clear errors."""

import json

import numpy as np
import pandas as pd
import pytest

from sphflow.cli import main


def test_bench_writes_every_figure(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--dp", "0.05", "--steps", "3", "--json", str(out)]) == 0
    fig = json.loads(out.read_text())
    for key in ("particles", "steps", "wall_time_s", "particle_steps_per_s", "pair_interactions_per_s",
                "bytes_per_particle", "numba_threads"):
        assert key in fig
    assert fig["steps"] == 3 and fig["particles"] > 0 and fig["pair_interactions_per_s"] > 0
    printed = capsys.readouterr().out
    assert "pair interactions per s" in printed and "bytes per particle" in printed


def test_bench_rejects_bad_spacing(capsys):
    assert main(["bench", "--dp", "-1"]) == 2
    assert "--dp = -1.0 is out of range" in capsys.readouterr().err


def test_check_dam_break_writes_picture_and_tables(tmp_path):
    assert main(["check", "dam_break", "--divisions", "8", "--out", str(tmp_path)]) == 0
    folder = tmp_path / "dam_break"
    for name in ("front.png", "front.svg", "front_history.csv", "front_comparison.csv", "config.json"):
        assert (folder / name).stat().st_size > 0
    config = json.loads((folder / "config.json").read_text())
    assert config["numerics"]["dp"] == pytest.approx(0.146 / 8)


def test_check_dam_break_at_several_spacings_writes_the_convergence_table(tmp_path, capsys):
    assert main(["check", "dam_break", "--divisions", "6", "8", "--out", str(tmp_path)]) == 0
    folder = tmp_path / "dam_break"
    for name in ("convergence.csv", "convergence_gaps.csv", "convergence.png", "L6/front.png", "L8/front_comparison.csv"):
        assert (folder / name).stat().st_size > 0
    table = pd.read_csv(folder / "convergence.csv")
    assert {"Z_L/6", "Z_L/8", "error_L/6", "error_L/8"} <= set(table.columns)
    assert "observed order" in capsys.readouterr().out


def test_check_inflow_2d_writes_its_picture_and_both_snapshots_per_offset(tmp_path, capsys):
    assert main(["check", "inflow_2d", "--dp", "0.01", "--out", str(tmp_path)]) == 0
    folder = tmp_path / "inflow_2d"
    for offset in ("1", "1.5", "2"):
        for suffix in ("", "_early"):
            assert (folder / f"inflow_snapshot_{offset}{suffix}.npz").stat().st_size > 0
    assert (folder / "inflow_2d.png").stat().st_size > 0
    assert capsys.readouterr().out.count("particles bouncing") == 3


def test_check_rejects_a_repeated_spacing(capsys):
    assert main(["check", "dam_break", "--divisions", "8", "8"]) == 2
    assert "repeats a spacing" in capsys.readouterr().err


def test_check_rejects_too_coarse_spacing(capsys):
    assert main(["check", "dam_break", "--divisions", "2"]) == 2
    assert "--divisions = 2 is out of range" in capsys.readouterr().err


def test_bench_scaling_reports_ratios_of_k_copies_of_the_scene(tmp_path, capsys):
    out = tmp_path / "scaling.json"
    assert main(["bench", "--dp", "0.05", "--steps", "2", "--scaling", "3", "--json", str(out)]) == 0
    fig = json.loads(out.read_text())
    runs, summary = fig["runs"], fig["scaling"]
    assert [r["copies"] for r in runs] == [1, 3, 1, 3]
    # Three tanks, each with its own walls: exactly three times the particles, and three times
    # the pair interactions to within the copies' round-off divergence (settled to 0.2 s here).
    assert summary["particle_ratio"] == 3.0 == runs[1]["particles"] / runs[0]["particles"]
    assert runs[1]["fluid_particles"] == 3 * runs[0]["fluid_particles"]
    for ratio in summary["pair_interactions_per_step_ratios"]:
        assert ratio == pytest.approx(3.0, rel=0.01)
    assert len(summary["cost_per_particle_step_ratios"]) == 2
    assert summary["cost_per_particle_step_median"] == pytest.approx(np.median(summary["cost_per_particle_step_ratios"]))
    best = min(r["seconds_per_step"] for r in runs[1::2]) / min(r["seconds_per_step"] for r in runs[::2]) / 3.0
    assert summary["cost_per_particle_step_best_blocks"] == pytest.approx(best)
    printed = capsys.readouterr().out
    assert "3 copies of the scene one after another" in printed and "fastest blocks" in printed


def test_bench_rejects_bad_scaling_before_compute(capsys):
    assert main(["bench", "--scaling", "1"]) == 2
    assert "--scaling = 1 is out of range: allowed an integer >= 2 copies" in capsys.readouterr().err
    assert main(["bench", "--scaling", "2", "--alternations", "0"]) == 2
    assert "--alternations = 0 is out of range" in capsys.readouterr().err
