"""One lookup from a configuration to its run kind (sphflow.run.kinds), and one rule for the
watched sections and the carry time (sphflow.scenes.steady_watch) that every user shares.

Nothing here simulates: the scenes are built at coarse spacings (about a second each) and the
kinds' run functions are replaced where run_one is followed through.
"""

import dataclasses
import math

import pytest

from sphflow.api import build_simulation
from sphflow.config import ConfigError, RunConfig
from sphflow.io.runfile import REQUIRED_BY_KIND
from sphflow.run import RUN_KINDS, run_kind_of, run_one
from sphflow.run.kinds import CONDUIT_RUN, INFLOW_2D_RUN
from sphflow.run.recorder import Recorder
from sphflow.scenefile import load_scene_file
from sphflow.scenes import SCENES
from sphflow.scenes.conduit import run_time_needed
from sphflow.scenes.steady_watch import TRANSITS_BEFORE_STEADY

#: Every scene file that ships with the studies, and the kind that runs it.
SCENE_FILES = {"calibration_helical.toml": CONDUIT_RUN, "no_turning.toml": CONDUIT_RUN,
               "straight_pipe.toml": CONDUIT_RUN, "inflow_2d.toml": INFLOW_2D_RUN}


@pytest.mark.parametrize("name, kind", SCENE_FILES.items())
def test_each_runnable_scene_file_is_run_by_its_kind(name, kind):
    config = load_scene_file(f"studies/scenes/{name}")
    assert run_kind_of(config) is kind
    assert kind.required_variables == REQUIRED_BY_KIND[kind.name]


def test_every_scene_has_one_kind_or_none_and_the_others_are_refused_clearly():
    runnable = {scene: kind for kind in RUN_KINDS.values() for scene in kind.scenes}
    assert set(runnable) == {"pipe_bend", "straight_pipe", "channel_2d"}
    assert sum(len(kind.scenes) for kind in RUN_KINDS.values()) == len(runnable)  # no scene in two kinds
    for name, scene_class in SCENES.items():
        config = RunConfig(scene=scene_class())
        if name in runnable:
            assert run_kind_of(config) is runnable[name]
            continue
        with pytest.raises(ConfigError) as refused:
            run_kind_of(config)
        message = str(refused.value)
        assert f"scene.name = {name!r} is not allowed here" in message, message
        assert "allowed pipe_bend, straight_pipe or channel_2d, the scenes with a run file (a conduit run or a 2D " \
               "inflow test)" in message, message
        assert "sphflow check" in message, message


def test_a_scene_no_kind_knows_is_refused_before_any_compute():
    @dataclasses.dataclass(frozen=True)
    class Nonesuch:
        name = "nonesuch"

    with pytest.raises(ConfigError, match=r"scene.name = 'nonesuch' is not allowed here: allowed pipe_bend"):
        run_kind_of(RunConfig(scene=Nonesuch()))


def test_run_one_hands_the_configuration_to_its_kinds_run(tmp_path, monkeypatch):
    calls = []

    def fake_run(*args):
        calls.append(args)
        return "stable"

    monkeypatch.setitem(RUN_KINDS, INFLOW_2D_RUN.name, dataclasses.replace(INFLOW_2D_RUN, run=fake_run))
    config = load_scene_file("studies/scenes/inflow_2d.toml")
    assert run_one(config, tmp_path / "run.nc", checkpoint_every=0.0) == "stable"
    assert calls == [(config, tmp_path / "run.nc", None, None, False, (), None, 0.0, True)]


@pytest.mark.parametrize("name", ["calibration_helical.toml", "straight_pipe.toml"])
def test_the_watched_sections_and_carry_time_are_one_rule(name):
    """The built scene's facts, the recorder, the gauge match's settle time and the scene's
    shortest t_end all take the watched sections and the carry time from SteadyWatch."""
    config = load_scene_file(f"studies/scenes/{name}", {"numerics.dp": 0.02})
    sim, setup = build_simulation(config)
    facts = setup.facts
    watch = facts.watch
    kinds = [sec.kind for sec in facts.sections]
    assert [kinds[k] for k in watch.watched] == [k for k in kinds if k in ("gauge", "bend")]
    farthest = max(sec.s for sec in facts.sections if sec.kind in ("gauge", "bend"))
    assert watch.carry_time == pytest.approx((farthest - facts.centreline.s_inflow) / facts.mean_velocity, rel=1e-12)
    recorder = Recorder(config, setup)
    assert recorder.carry_time == watch.carry_time
    assert list(recorder.watched) == list(watch.watched)
    t = config.time
    assert recorder.earliest_stop == max(t.min_time, TRANSITS_BEFORE_STEADY * watch.transit_time)
    controller = facts.gauge_controller
    if controller is not None and t.stop_when_steady:
        assert controller.settle_time == watch.carry_time + 2.0 * t.steady_window
    needed, _ = run_time_needed(config.scene, config)
    assert needed == pytest.approx(max(watch.carry_time + 2.0 * t.steady_window, watch.transits_before_steady),
                                   rel=1e-9)
    assert math.isfinite(needed)
