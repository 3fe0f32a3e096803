"""The geometry-only particle and memory estimate (sphflow.scenes.estimate, sphflow.memory)
against real built scenes, and the refusal of what does not fit, before anything is built.

Tolerance: 10% between the estimate and the built scene, for the particle slots, the developed
particle count of the dry run, the cells of the neighbour grid and the bytes. The estimate
follows the builders' lattices by arithmetic, so what differs is rounding at the ends of
lattice rows and stations (at most a few particles per row: 0.3% on the conduits at 15 mm,
measured) and, for a preloaded buffer, the column's particles per slice, which the estimate
takes from the uniform flow instead of choosing the column (the cell box of a preloaded bend
at 15 mm: 12% short; not in this table). 10% is still far tighter than what a forgotten part
would cost: the walls are 40-50% of a conduit's slots at these spacings, the recycled pool
30-50%, the cell table 15-30% of its bytes. The memory itself is compared with what the code
holds (Simulation.nbytes, the bench's bytes per particle) and with the tracemalloc peak of the
build, which the estimate must cover (it is the larger of the two, per slot measured once).
"""

from __future__ import annotations

import time
import tracemalloc
from dataclasses import replace
from pathlib import Path

import pytest

from sphflow import memory
from sphflow.checks.bench import bench_config
from sphflow.cli import main
from sphflow.config import NumericsConfig, RunConfig, TimeConfig
from sphflow.memory import Available, MemoryRefusal, check_memory, estimate_memory, fitting_dp
from sphflow.scenefile import load_scene_file
from sphflow.scenes import Channel2D, DamBreak2D, PipeBend
from sphflow.scenes.conduit_facts import ConduitFacts
from sphflow.scenes.estimate import particle_count
from sphflow.sph.neighbours import CELLS_PER_SUPPORT, CellGrid
from sphflow.sph.state import BUFFER, WALL
from sphflow.study.executors import RunTask, execute_run

REPO = Path(__file__).resolve().parents[1]
SCENES = REPO / "studies" / "scenes"
TOLERANCE = 0.10


def scene_config(name: str, dp: float, **overrides) -> RunConfig:
    return load_scene_file(SCENES / name, {"numerics.dp": dp, **overrides})


CASES = [
    ("calibration bend", lambda dp: scene_config("calibration_helical.toml", dp), (0.015, 0.01)),
    ("bend, no prefill, sloped", lambda dp: scene_config("calibration_helical.toml", dp, **{
        "scene.prefill": False, "scene.bottom_slope": 0.05}), (0.015, 0.0125)),
    ("bend, buffer rows by hand", lambda dp: scene_config("calibration_helical.toml", dp, **{
        "scene.buffer_rows": 5}), (0.015, 0.0125)),
    ("straight pipe", lambda dp: scene_config("straight_pipe.toml", dp), (0.015, 0.01)),
    ("2D inflow channel", lambda dp: scene_config("inflow_2d.toml", dp), (0.005, 0.0025)),
    ("2D inflow channel, preload", lambda dp: scene_config("inflow_2d.toml", dp, **{
        "scene.inflow_mode": "preload", "scene.prefill": True}), (0.005, 0.0025)),
    ("dam break (check)", lambda dp: RunConfig(scene=DamBreak2D(), numerics=NumericsConfig(dp=dp)),
     (0.146 / 8, 0.146 / 20)),
    ("bench scene", lambda dp: bench_config(dp), (0.05, 0.04)),
    ("bench scene, 3 copies", lambda dp: bench_config(dp, 3), (0.05,)),
]


@pytest.mark.parametrize("name, make, spacings", CASES, ids=[c[0] for c in CASES])
def test_estimate_matches_the_built_scene(name, make, spacings):
    for dp in spacings:
        config = make(dp)
        count = particle_count(config)
        setup = config.scene.build(config)
        state = setup.state
        assert count.slots == pytest.approx(state.n_total, rel=TOLERANCE), (name, dp)
        grid = CellGrid(setup.domain_lo, setup.domain_hi, 2.0 * config.numerics.h, setup.dims, CELLS_PER_SUPPORT)
        assert memory.grid_cells(count, config) == pytest.approx(grid.ncells, rel=TOLERANCE), (name, dp)
        kind = state.kind[: state.n_active]
        facts = setup.facts
        if isinstance(facts, ConduitFacts):  # the dry run's developed conduit: walls, buffer, the reach full at h0
            line = facts.centreline
            fluid = memory_free_flow_area(facts) * (line.s_outflow - line.s_inflow) / dp**3
            developed = int(((kind == WALL) | (kind == BUFFER)).sum()) + fluid
        elif config.scene.name == "channel_2d":
            developed = int(((kind == WALL) | (kind == BUFFER)).sum()) + facts.rows * config.scene.length / dp
        else:
            developed = state.n_active
        assert count.developed == pytest.approx(developed, rel=TOLERANCE), (name, dp)


def memory_free_flow_area(facts) -> float:
    from sphflow.hydraulics import flow_area

    return float(flow_area(facts.h0, facts.diameter))


@pytest.mark.parametrize("make, dp", [(lambda dp: scene_config("calibration_helical.toml", dp), 0.01),
                                      (lambda dp: scene_config("straight_pipe.toml", dp), 0.01),
                                      (lambda dp: scene_config("inflow_2d.toml", dp), 0.0025)],
                         ids=["bend", "straight pipe", "2D channel"])
def test_bytes_cover_the_build_peak_and_match_what_the_simulation_holds(make, dp):
    from sphflow.sph.simulation import Simulation

    config = make(dp)
    estimate = estimate_memory(config)
    tracemalloc.start()
    try:
        setup = config.scene.build(config)
        _, build_peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    sim = Simulation(setup.state, setup.domain_lo, setup.domain_hi, setup.dims, config.fluid, config.numerics)
    held = sim.nbytes()  # the bench's bytes per particle times the particles
    running = estimate.slots * memory.state_bytes_per_slot() + estimate.cells * memory.grid_bytes_per_cell()
    assert running == pytest.approx(held, rel=TOLERANCE)
    assert build_peak <= estimate.bytes <= (1.0 + 3 * TOLERANCE) * max(build_peak, held)


def test_refused_before_the_scene_is_built_naming_dp_estimate_limit_and_a_dp_that_fits(monkeypatch, tmp_path, capsys):
    def no_build(self, config):
        raise AssertionError("the scene was built")

    monkeypatch.setattr(PipeBend, "build", no_build)
    monkeypatch.setattr(memory, "available_memory", lambda: Available(23e9, "this test's machine has available"))
    started = time.perf_counter()
    code = main(["run", str(SCENES / "calibration_helical.toml"), "--set", "numerics.dp=0.0005",
                 "--out", str(tmp_path)])
    assert code == 2 and time.perf_counter() - started < 10.0
    err = capsys.readouterr().err
    assert "numerics.dp = 0.0005 m is too fine for this machine's memory" in err
    assert "particle slots, about" in err and " GB" in err
    assert "more than the limit of 20.7 GB (90% of the 23 GB this test's machine has available)" in err
    suggested = float(err.split("numerics.dp >= ")[1].split(" m fits")[0])
    limit = 0.9 * 23e9
    config = scene_config("calibration_helical.toml", 0.0005)
    assert estimate_memory(replace(config, numerics=replace(config.numerics, dp=suggested))).bytes <= limit
    assert estimate_memory(replace(config, numerics=replace(config.numerics, dp=0.98 * suggested))).bytes > limit
    assert fitting_dp(config, limit) == suggested
    assert list(tmp_path.iterdir()) == []  # no run file, log or lock


def test_an_absurd_spacing_is_refused_by_name_on_any_machine(capsys):
    code = main(["run", str(SCENES / "calibration_helical.toml"), "--set", "numerics.dp=1e-300"])
    assert code == 2
    err = capsys.readouterr().err
    assert "numerics.dp = 1e-300 m is too fine for this machine's memory" in err and "overflows" in err
    assert "Maximum allowed size" not in err


def test_sweep_and_its_dry_run_refuse_with_the_same_estimate_without_building(monkeypatch, tmp_path, capsys):
    from sphflow.study.cli import main as sweep_main

    def no_build(self, config):
        raise AssertionError("the scene was built")

    monkeypatch.setattr(PipeBend, "build", no_build)
    monkeypatch.setattr(memory, "available_memory", lambda: Available(23e9, "this test's machine has available"))
    scenes = tmp_path / "scenes"
    scenes.mkdir()
    (scenes / "cal.toml").write_text((SCENES / "calibration_helical.toml").read_text())
    study = tmp_path / "fine.toml"
    study.write_text('[study]\nname = "fine"\nscene = "scenes/cal.toml"\n[grid]\nnumerics.dp = [0.0005, 0.015]\n')
    out = tmp_path / "results"
    assert sweep_main(["sweep", str(study), "--dry-run", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert "does not fit in this machine's memory" in captured.out  # the 0.5 mm run's line of the plan
    assert "particles, ~" in captured.out  # the 15 mm run's estimate is still listed
    config = scene_config("calibration_helical.toml", 0.0005)
    expected = str(check_memory_message(config, "this test's machine has available"))
    assert expected.split("m is too fine")[1] in captured.err
    assert not out.exists()
    assert sweep_main(["sweep", str(study), "--executor", "serial", "--out", str(out),
                       "--run-function", "test_study_fakes:broken_run"]) == 2
    assert "numerics.dp = 0.0005 m is too fine" in capsys.readouterr().err and not (out / "fine").exists()


def check_memory_message(config, source) -> MemoryRefusal:
    with pytest.raises(MemoryRefusal) as err:
        check_memory(config, available=Available(23e9, source))
    return err.value


def test_a_worker_refuses_a_run_its_machine_cannot_hold_without_trying_it(monkeypatch, tmp_path):
    monkeypatch.setattr(memory, "available_memory", lambda: Available(1e6, "this test's worker has available"))
    config = scene_config("calibration_helical.toml", 0.015)
    called = []
    task = RunTask("abc", "big", config, str(tmp_path / "abc.nc"), str(tmp_path / "abc.log"))
    outcome = execute_run(task, lambda *a, **k: called.append(a))
    assert outcome.state == "failed" and not called
    assert "numerics.dp = 0.015 m is too fine" in outcome.message and "host" in outcome.message


def test_check_and_bench_refuse_spacings_that_do_not_fit(capsys):
    assert main(["check", "dam_break", "--divisions", "400000"]) == 2
    err = capsys.readouterr().err
    assert "--divisions = 400000 is out of range for this machine" in err and "dp >= " in err
    assert main(["check", "inflow_2d", "--dp", "1e-7"]) == 2
    assert "--dp = 1e-07 m is too fine for this machine's memory" in capsys.readouterr().err
    assert main(["bench", "--dp", "0.0001"]) == 2
    assert "--dp = 0.0001 m is too fine for this machine's memory" in capsys.readouterr().err


def test_the_estimate_costs_nothing_at_any_spacing():
    config = scene_config("calibration_helical.toml", 0.015)
    for dp in (1e-3, 1e-5, 1e-9, 1e-300):
        started = time.perf_counter()
        estimate = estimate_memory(replace(config, numerics=replace(config.numerics, dp=dp)))
        assert time.perf_counter() - started < 2.0 and estimate.bytes > 1e9
    channel = RunConfig(scene=Channel2D(), numerics=NumericsConfig(dp=1e-300), time=TimeConfig(t_end=0.3))
    assert estimate_memory(channel).bytes > 1e12
