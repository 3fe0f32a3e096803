"""The command line as a user runs it: bench figures, check outputs, clear errors."""

import json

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


def test_check_rejects_too_coarse_spacing(capsys):
    assert main(["check", "dam_break", "--divisions", "2"]) == 2
    assert "--divisions = 2 is out of range" in capsys.readouterr().err


def test_bench_scaling_reports_ratios_of_a_wider_scene(tmp_path, capsys):
    out = tmp_path / "scaling.json"
    assert main(["bench", "--dp", "0.05", "--steps", "2", "--scaling", "3", "--json", str(out)]) == 0
    fig = json.loads(out.read_text())
    runs, summary = fig["runs"], fig["scaling"]
    assert [r["width_factor"] for r in runs] == [1.0, 3.0, 1.0, 3.0]
    # Everything but the two side walls is three times as wide; at this coarse dp those walls
    # are a large share of the particles, so the ratio is below 3 but well above 2.
    assert 2.0 < summary["particle_ratio"] < 3.0
    assert summary["particle_ratio"] == pytest.approx(runs[1]["particles"] / runs[0]["particles"])
    assert len(summary["cost_per_particle_step_ratios"]) == len(summary["cost_per_pair_interaction_ratios"]) == 2
    block_pairs = [r["pair_interactions"] / r["steps"] for r in runs]
    assert summary["pair_interactions_per_step_ratios"][0] == pytest.approx(block_pairs[1] / block_pairs[0])
    printed = capsys.readouterr().out
    assert "cost per particle-step" in printed and "cost per pair interaction" in printed


def test_bench_rejects_bad_scaling_before_compute(capsys):
    assert main(["bench", "--scaling", "0.5"]) == 2
    assert "--scaling = 0.5 is out of range" in capsys.readouterr().err
    assert main(["bench", "--scaling", "2", "--alternations", "0"]) == 2
    assert "--alternations = 0 is out of range" in capsys.readouterr().err
