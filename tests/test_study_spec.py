"""Study files: expansion into content-addressed runs, and errors that name file, key and problem.

Every bad study file must fail before any compute with a message that names the file, the
key (table, case or parameter) and the problem; validation of each run goes through
sphflow.config.validate. The shipped studies/*.toml must all load (scene files the lead has
not written yet are stood in for by pipe-bend defaults).
"""

from __future__ import annotations

import shutil
import textwrap
from pathlib import Path

import pytest

from sphflow.config import validate
from sphflow.study import StudyError, load_study, select_runs

REPO = Path(__file__).resolve().parents[1]

SCENE = """
[scene]
name = "pipe_bend"
upstream_length = 0.6
downstream_length = 0.5

[numerics]
dp = 0.012

[time]
t_end = 2.0  # the slowest grid below (h0/D = 0.5, Fr0 = 1.5) needs 1.88 s to become steady
"""


def write_study(folder: Path, body: str, name: str = "study.toml") -> Path:
    """A study file next to scenes/bend.toml (a coarse pipe bend; never computed here)."""
    (folder / "scenes").mkdir(exist_ok=True)
    (folder / "scenes" / "bend.toml").write_text(SCENE)
    path = folder / name
    path.write_text(textwrap.dedent(body))
    return path


HEAD = """
[study]
name = "t"
scene = "scenes/bend.toml"
"""

#: Two explicit cases of HEAD's scene, either side of the synthetic onset (test_study_fakes).
TWO_CASES = HEAD + """
    [[case]]
    name = "slow"
    scene.froude = 1.5
    [[case]]
    name = "fast"
    scene.froude = 3.0
"""


def test_grid_is_a_cartesian_product_with_labels_and_run_ids(tmp_path):
    study = load_study(write_study(tmp_path, HEAD + """
        [numerics]
        alpha = 0.0

        [grid]
        scene.h0_over_D = [0.5, 0.6]
        scene.froude = [1.5, 2.0, 3.0]
    """))
    assert len(study.runs) == 6
    assert study.axes == ("scene.h0_over_D", "scene.froude")
    assert study.runs[0].label == "grid/h0_over_D=0.5,froude=1.5"
    assert study.runs[-1].label == "grid/h0_over_D=0.6,froude=3"
    assert len({r.run_id for r in study.runs}) == 6
    assert all(r.config.numerics.alpha == 0.0 and r.config.numerics.dp == 0.012 for r in study.runs)
    assert select_runs(study.runs, ["*h0_over_D=0.6*"]) == list(study.runs[3:])


def test_run_ids_depend_on_parameters_not_on_names_or_order(tmp_path):
    one = load_study(write_study(tmp_path, HEAD + """
        [[grid]]
        name = "a"
        numerics.alpha = [0.0, 0.1]
        [[case]]
        name = "fine"
        numerics.dp = 0.01
    """, "one.toml"))
    two = load_study(write_study(tmp_path, HEAD + """
        [[case]]
        name = "other name"
        numerics.dp = 0.010
        [[grid]]
        name = "b"
        numerics.alpha = [0.1, 0]
    """, "two.toml"))
    assert {r.run_id for r in one.runs} == {r.run_id for r in two.runs}


def test_cases_may_start_from_another_scene_file(tmp_path):
    path = write_study(tmp_path, HEAD + """
        [numerics]
        alpha = 0.01
        [[case]]
        name = "straight"
        scene_file = "scenes/straight.toml"
        scene.length = 0.8
    """)
    (tmp_path / "scenes" / "straight.toml").write_text('[scene]\nname = "straight_pipe"\n[numerics]\ndp = 0.012\n')
    (run,) = load_study(path).runs
    assert run.config.scene.name == "straight_pipe" and run.config.scene.length == 0.8
    assert run.config.numerics.alpha == 0.01  # study-wide changes apply on top of the case's file


@pytest.mark.parametrize("body, expected", [
    ("[study]\nscene = 'scenes/bend.toml'\ncolour = 1\n[grid]\nnumerics.alpha = [0.0]\n",
     ["[study]", "unknown key 'colour'"]),
    (HEAD + "[numerics]\nfoo = 1\n[grid]\nnumerics.alpha = [0.0]\n", ["numerics.foo", "unknown key 'foo'"]),
    (HEAD + "[grid]\nnumerics.alpha = [0.0]\nmesh.size = [1]\n", ["[grid 'grid']", "unknown key 'mesh.size'"]),
    (HEAD + "[[case]]\nname = 'x'\nnumerics.dp = 'fine'\n", ["case 'x'", "numerics.dp", "wrong type"]),
    (HEAD + "[grid]\nnumerics.alpha = 0.1\n", ["[grid 'grid'] numerics.alpha", "wrong type", "list"]),
    (HEAD + "[onset]\nh0_over_D = [0.6]\nmax_runs = 'many'\n", ["[onset] max_runs", "wrong type"]),
    (HEAD + "[grid]\nnumerics.alpha = []\n", ["[grid 'grid'] numerics.alpha", "empty axis"]),
    (HEAD + "[onset]\nh0_over_D = []\n", ["[onset] h0_over_D", "empty axis"]),
    (HEAD + "[grid]\nnumerics.courant = [0.3, 1.5]\n",
     ["case 'grid/courant=1.5'", "numerics.courant = 1.5 is out of range", "(0, 1)"]),
    (HEAD + "[grid]\nscene.h0_over_D = [1.2]\n", ["case 'grid/h0_over_D=1.2'", "scene.h0_over_D", "out of range"]),
    (HEAD + "[onset]\nh0_over_D = [0.6]\ntolerance = -1\n", ["[onset] tolerance", "out of range"]),
    (HEAD + "[grid]\nnumerics.alpha = [0.0, 0.1]\n[[case]]\nname = 'baseline'\nnumerics.alpha = 0\n",
     ["duplicate runs", "'grid/alpha=0'", "'baseline'"]),
    (HEAD + "[[case]]\nname = 'a'\nfluid.rho0 = 1000\n[[case]]\nname = 'b'\nfluid.rho0 = 1000.0\n",
     ["duplicate runs", "'a'", "'b'"]),
    (HEAD + "[[case]]\nname = 'a'\nnumerics.alpha = 0.1\n[[case]]\nname = 'a'\nnumerics.alpha = 0.2\n",
     ["two runs are labelled 'a'"]),
    ("[study]\nscene = 'scenes/nowhere.toml'\n[grid]\nnumerics.alpha = [0.0]\n",
     ["[study] scene", "no such scene file"]),
    (HEAD, ["the study has no runs"]),
    (HEAD + "[grid\n", ["not valid TOML"]),
])
def test_bad_study_files_name_file_key_and_problem(tmp_path, body, expected):
    path = write_study(tmp_path, body)
    with pytest.raises(StudyError) as err:
        load_study(path)
    message = str(err.value)
    assert str(path) in message
    for part in expected:
        assert part in message


def test_onset_needs_a_pipe_bend_scene(tmp_path):
    path = write_study(tmp_path, """
        [study]
        scene = "scenes/tank.toml"
        [onset]
        h0_over_D = [0.6]
    """)
    (tmp_path / "scenes" / "tank.toml").write_text('[scene]\nname = "hydrostatic_tank"\n[numerics]\ndp = 0.01\n')
    with pytest.raises(StudyError, match=r"\[onset\] needs a pipe-bend scene.*lacks h0_over_D"):
        load_study(path)


def test_a_study_refuses_a_scene_without_a_run_file_before_any_run(tmp_path):
    path = write_study(tmp_path, """
        [study]
        scene = "scenes/tank.toml"
        [grid]
        numerics.alpha = [0.0, 0.1]
    """)
    (tmp_path / "scenes" / "tank.toml").write_text('[scene]\nname = "hydrostatic_tank"\n[numerics]\ndp = 0.01\n')
    with pytest.raises(StudyError) as err:
        load_study(path)
    message = str(err.value)
    for part in (str(path), "case 'grid/alpha=0'", "scene.name = 'hydrostatic_tank'",
                 "pipe_bend, straight_pipe or channel_2d", "sphflow check"):
        assert part in message


def test_a_study_of_the_inflow_test_loads_and_may_not_mix_with_conduit_runs(tmp_path):
    (tmp_path / "scenes").mkdir(exist_ok=True)
    (tmp_path / "scenes" / "channel.toml").write_text('[scene]\nname = "channel_2d"\n[numerics]\ndp = 0.005\n')
    (tmp_path / "scenes" / "bend.toml").write_text('[scene]\nname = "pipe_bend"\n[time]\nt_end = 3.0\n')
    path = write_study(tmp_path, """
        [study]
        scene = "scenes/channel.toml"
        [grid]
        scene.buffer_offset_dp = [1.0, 2.0]
    """)
    assert [r.label for r in load_study(path).runs] == ["grid/buffer_offset_dp=1", "grid/buffer_offset_dp=2"]
    mixed = write_study(tmp_path, """
        [study]
        scene = "scenes/channel.toml"
        [[case]]
        name = "channel"
        [[case]]
        name = "bend"
        scene_file = "scenes/bend.toml"
    """, "mixed.toml")
    with pytest.raises(StudyError, match=r"case 'channel' is a 2D inflow test .* case 'bend' a conduit run: put them "
                                         r"in separate studies"):
        load_study(mixed)


def test_a_too_low_sound_speed_needs_an_explicit_opt_in(tmp_path):
    case = HEAD + "[[case]]\nname = 'slow_sound'\nfluid.sound_speed = 15.0\n"
    with pytest.raises(StudyError, match=r"case 'slow_sound': fluid.sound_speed = 15.0 m/s is too low"):
        load_study(write_study(tmp_path, case, "refused.toml"))
    (run,) = load_study(write_study(tmp_path, case + "allow_unsafe = ['fluid.sound_speed']\n", "allowed.toml")).runs
    assert run.allow_unsafe == ("fluid.sound_speed",) and run.config.fluid.sound_speed == 15.0
    # the opt-in lets that one check pass, not the others
    bad = case + "allow_unsafe = ['fluid.sound_speed']\nnumerics.courant = 2.0\n"
    with pytest.raises(StudyError, match="numerics.courant = 2.0 is out of range"):
        load_study(write_study(tmp_path, bad, "still_bad.toml"))
    with pytest.raises(ValueError, match="cannot be let pass"):
        validate(run.config, allow_unsafe=["numerics.courant"])


STAND_INS = {
    "calibration_helical.toml": '[scene]\nname = "pipe_bend"\n',
    "no_turning.toml": '[scene]\nname = "pipe_bend"\nfroude = 1.6\n',
    "straight_pipe.toml": '[scene]\nname = "straight_pipe"\n',
    "inflow_2d.toml": '[scene]\nname = "channel_2d"\n[numerics]\ndp = 0.001\n',
}


@pytest.mark.parametrize("name", sorted(p.name for p in (REPO / "studies").glob("*.toml")))
def test_shipped_study_files_load(tmp_path, name):
    """Each shipped study validates every run; missing lead-owned scene files get stand-ins."""
    from sphflow.scenes import SCENES

    shutil.copy(REPO / "studies" / name, tmp_path / name)
    (tmp_path / "scenes").mkdir()
    real = REPO / "studies" / "scenes"
    for scene, text in STAND_INS.items():
        target = tmp_path / "scenes" / scene
        if (real / scene).is_file():
            shutil.copy(real / scene, target)
        elif name != "inflow_2d.toml" or "channel_2d" in SCENES:
            target.write_text(text)
    if not (tmp_path / "scenes" / "inflow_2d.toml").exists() and name == "inflow_2d.toml":
        pytest.skip("neither studies/scenes/inflow_2d.toml nor the channel_2d scene exists yet")
    study = load_study(tmp_path / name)
    assert study.runs or study.onset
    assert study.description.strip() and study.title


def test_sphflow_run_refuses_a_verification_scene_before_any_compute(tmp_path, capsys):
    from sphflow.cli import main

    scene = tmp_path / "tank.toml"
    scene.write_text('[scene]\nname = "hydrostatic_tank"\n[numerics]\ndp = 0.01\n')
    out = tmp_path / "out"
    assert main(["run", str(scene), "--out", str(out)]) != 0
    message = capsys.readouterr().err
    assert "scene.name = 'hydrostatic_tank' is not allowed here" in message and "sphflow check" in message
    assert not out.exists()


def test_sphflow_run_runs_one_inflow_test_and_prints_its_results(tmp_path, capsys):
    from sphflow.cli import main

    out = tmp_path / "out"
    sets = ["numerics.dp=0.005", "scene.length=0.1", "time.t_end=0.1"]
    assert main(["run", str(REPO / "studies" / "scenes" / "inflow_2d.toml"), "--out", str(out),
                 *[a for kv in sets for a in ("--set", kv)]]) == 0
    printed = capsys.readouterr().out
    assert "outcome          stable" in printed and "bouncing" in printed and "smallest gap" in printed
    assert len(list(out.glob("*.nc"))) == 1
