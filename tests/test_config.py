"""Tests for sphflow.config: defaults, validation messages, run identity, overrides.

No simulation is run and no particles are built: every check here is on the
configuration tree alone.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path

import netCDF4
import pytest

from sphflow.config import (
    PROVENANCE_ONLY,
    SCHEMA_VERSION,
    ConfigError,
    FluidConfig,
    NumericsConfig,
    OutputConfig,
    RunConfig,
    TimeConfig,
    canonical_json,
    check_backend,
    dataclass_from_mapping,
    identity_dict,
    to_dict,
    run_id,
    validate,
    with_overrides,
)
from sphflow.scenefile import config_from_mapping
from sphflow.scenes import SCENES, DamBreak2D, DamBreakObstacle, HydrostaticTank

DP = 0.0125  # a coarse spacing at which every default scene is resolved


def cfg(scene=None, fluid=None, numerics=None, time=None, output=None) -> RunConfig:
    """A RunConfig with dp = DP unless numerics is given."""
    return RunConfig(
        scene=HydrostaticTank() if scene is None else scene,
        fluid=FluidConfig() if fluid is None else fluid,
        numerics=NumericsConfig(dp=DP) if numerics is None else numerics,
        time=TimeConfig() if time is None else time,
        output=OutputConfig() if output is None else output,
    )


@pytest.fixture
def no_build(monkeypatch):
    """Make building any scene fail the test: validation must never get that far."""

    def forbidden(self, config):  # pragma: no cover - only runs on a defect
        pytest.fail(f"{type(self).__name__}.build was called during validation")

    for cls in SCENES.values():
        monkeypatch.setattr(cls, "build", forbidden)


# --------------------------------------------------------------------------- defaults


@pytest.mark.parametrize("scene_cls", [HydrostaticTank, DamBreak2D, DamBreakObstacle])
def test_default_scene_validates(scene_cls, no_build):
    config = cfg(scene=scene_cls())
    assert validate(config) is config  # returned unchanged, for chaining


def test_default_numerics_validate_for_2d_scenes(no_build):
    # The package-wide default dp (4.5 mm) is fine for the 2D scenes.
    for scene in (HydrostaticTank(), DamBreak2D()):
        validate(RunConfig(scene=scene))


def test_defaults_follow_reference_paper():
    f, n = FluidConfig(), NumericsConfig()
    assert f.rho0 == 1000.0
    assert f.gamma == 7.0
    assert f.sound_speed == 30.0
    assert n.courant == 0.3
    assert n.shepard_every == 35
    assert isinstance(n.shepard_every, int)
    assert n.coef_h == 1.0
    assert n.alpha == 0.0
    assert n.h == n.dp
    # XSPH and the tensile correction: off, as the seed's text states no such terms
    assert n.xsph_epsilon == 0.0 and n.tensile_correction is False
    # Tait B = c0^2 rho0 / gamma
    assert f.tait_b == pytest.approx(30.0**2 * 1000.0 / 7.0, rel=1e-15)


def test_config_error_is_value_error():
    assert issubclass(ConfigError, ValueError)


# --------------------------------------------------------------------------- bad values

# (case id, config, parameter named in the message, bad value, fragment of the allowed range)
BAD = [
    ("dp_zero", cfg(numerics=NumericsConfig(dp=0.0)), "numerics.dp", 0.0, "> 0"),
    ("dp_negative", cfg(numerics=NumericsConfig(dp=-1e-3)), "numerics.dp", -1e-3, "> 0"),
    ("courant_0", cfg(numerics=NumericsConfig(dp=DP, courant=0.0)), "numerics.courant", 0.0, "(0, 1)"),
    ("courant_1", cfg(numerics=NumericsConfig(dp=DP, courant=1.0)), "numerics.courant", 1.0, "(0, 1)"),
    ("courant_1.5", cfg(numerics=NumericsConfig(dp=DP, courant=1.5)), "numerics.courant", 1.5, "(0, 1)"),
    ("courant_neg", cfg(numerics=NumericsConfig(dp=DP, courant=-0.1)), "numerics.courant", -0.1, "(0, 1)"),
    ("gamma_1", cfg(fluid=FluidConfig(gamma=1.0)), "fluid.gamma", 1.0, "> 1"),
    ("gamma_0.5", cfg(fluid=FluidConfig(gamma=0.5)), "fluid.gamma", 0.5, "> 1"),
    ("alpha_neg", cfg(numerics=NumericsConfig(dp=DP, alpha=-0.01)), "numerics.alpha", -0.01, ">= 0"),
    ("shepard_neg", cfg(numerics=NumericsConfig(dp=DP, shepard_every=-1)), "numerics.shepard_every", -1,
     "integer >= 0"),
    ("shepard_float", cfg(numerics=NumericsConfig(dp=DP, shepard_every=3.5)), "numerics.shepard_every", 3.5,
     "integer >= 0"),
    ("coef_h_low", cfg(numerics=NumericsConfig(dp=DP, coef_h=0.4)), "numerics.coef_h", 0.4, "[0.5, 3]"),
    ("rho0_zero", cfg(fluid=FluidConfig(rho0=0.0)), "fluid.rho0", 0.0, "> 0"),
    ("rho0_neg", cfg(fluid=FluidConfig(rho0=-1000.0)), "fluid.rho0", -1000.0, "> 0"),
    ("t_end_zero", cfg(time=TimeConfig(t_end=0.0)), "time.t_end", 0.0, "> 0"),
    ("t_end_neg", cfg(time=TimeConfig(t_end=-1.0)), "time.t_end", -1.0, "> 0"),
    ("output_interval_gt_t_end", cfg(time=TimeConfig(t_end=0.5, output_interval=0.6)), "time.output_interval",
     0.6, "(0, t_end = 0.5]"),
    ("steady_noise_z_neg", cfg(time=TimeConfig(steady_noise_z=-1.0)), "time.steady_noise_z", -1.0, "[0, 5]"),
    ("xsph_neg", cfg(numerics=NumericsConfig(dp=DP, xsph_epsilon=-0.1)), "numerics.xsph_epsilon", -0.1, "[0, 1]"),
    ("xsph_above_1", cfg(numerics=NumericsConfig(dp=DP, xsph_epsilon=1.5)), "numerics.xsph_epsilon", 1.5, "[0, 1]"),
    ("dims_4_tank", cfg(scene=HydrostaticTank(dims=4)), "scene.dims", 4, "2 or 3"),
    ("dims_4_dam_break", cfg(scene=DamBreak2D(dims=4)), "scene.dims", 4, "allowed 2"),
    ("dims_3_dam_break", cfg(scene=DamBreak2D(dims=3)), "scene.dims", 3, "allowed 2"),
    ("tank_width_unresolved", cfg(scene=HydrostaticTank(width=0.001)), "scene.width", 0.001, ">= 4 dp"),
    ("tank_depth_unresolved", cfg(scene=HydrostaticTank(water_depth=0.02)), "scene.water_depth", 0.02, ">= 4 dp"),
    ("tank_breadth_unresolved_3d", cfg(scene=HydrostaticTank(dims=3, breadth=0.01)), "scene.breadth", 0.01,
     ">= 4 dp"),
    ("tank_width_negative", cfg(scene=HydrostaticTank(width=-0.1)), "scene.width", -0.1, "> 0"),
    ("tank_freeboard_negative", cfg(scene=HydrostaticTank(freeboard=-0.01)), "scene.freeboard", -0.01, ">= 0"),
    ("dam_column_unresolved", cfg(scene=DamBreak2D(column_width=0.02)), "scene.column_width", 0.02, ">= 4 dp"),
    ("dam_tank_too_short", cfg(scene=DamBreak2D(tank_length_ratio=1.0)), "scene.tank_length_ratio", 1.0, "> 1"),
    ("obstacle_tank_negative", cfg(scene=DamBreakObstacle(tank=(1.6, -0.67, 0.4))), "scene.tank[1]", -0.67, "> 0"),
]


@pytest.mark.parametrize("config, name, value, allowed", [c[1:] for c in BAD], ids=[c[0] for c in BAD])
def test_bad_value_is_rejected_with_named_parameter_value_and_range(config, name, value, allowed, no_build):
    with pytest.raises(ConfigError) as info:
        validate(config)
    msg = str(info.value)
    assert msg.startswith(name + " = "), msg
    assert repr(value) in msg, msg
    assert "allowed" in msg and allowed in msg, msg


def test_shepard_every_bool_is_rejected(no_build):
    with pytest.raises(ConfigError, match=r"numerics\.shepard_every = True"):
        validate(cfg(numerics=NumericsConfig(dp=DP, shepard_every=True)))


def test_shepard_every_bool_message_states_range(no_build):
    with pytest.raises(ConfigError, match="integer >= 0"):
        validate(cfg(numerics=NumericsConfig(dp=DP, shepard_every=True)))


@pytest.mark.parametrize("value", [1, 0, "yes", None])
def test_tensile_correction_must_be_a_bool(value, no_build):
    with pytest.raises(ConfigError, match=rf"numerics\.tensile_correction = {re.escape(repr(value))} has the wrong "
                                          r"type: allowed true or false"):
        validate(cfg(numerics=NumericsConfig(dp=DP, tensile_correction=value)))


@pytest.mark.parametrize("value", ["gpu", "CUDA", "", 1, None])
def test_backend_out_of_range_names_parameter_value_and_choices(value, no_build):
    with pytest.raises(ConfigError, match=rf"numerics\.backend = {re.escape(repr(value))} is out of range: "
                                          r"allowed 'cpu' or 'cuda'"):
        validate(cfg(numerics=NumericsConfig(dp=DP, backend=value)))


def test_cuda_backend_validates_without_a_gpu(no_build):
    """validate() checks the value only: a study is validated where its runs are planned, which
    need not be where they run; whether CUDA is there is asked when a run is built."""
    assert validate(cfg(numerics=NumericsConfig(dp=DP, backend="cuda"))).numerics.backend == "cuda"


def test_cuda_backend_without_numba_cuda_is_a_config_error_before_any_build(no_build, monkeypatch):
    import importlib.util

    from sphflow.api import build_simulation

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "numba_cuda" else real(name, *a))
    with pytest.raises(ConfigError, match=r"numerics\.backend = 'cuda' needs the numba-cuda package, which is not "
                                          r"installed: pip install -e '\.\[cuda\]'"):
        build_simulation(cfg(numerics=NumericsConfig(dp=DP, backend="cuda")))
    build_simulation_cpu = cfg(numerics=NumericsConfig(dp=DP, backend="cpu"))
    check_backend(build_simulation_cpu.numerics)  # cpu needs nothing


# a Python subprocess: not in the file's unit, which runs beside the numba warm-up (tests/conftest.py)
@pytest.mark.xdist_group("config_no_cuda")
def test_cuda_backend_on_a_machine_without_cuda_is_a_config_error_before_any_build(tmp_path):
    """Outside the simulator, on a machine without an NVIDIA driver (this one, CI's), numba-cuda
    installed or not: a ConfigError naming numerics.backend and how to install, and no scene built.
    Run in a fresh interpreter so that no earlier test's numba.cuda import (simulator) is reused."""
    import os
    import subprocess
    import sys

    script = tmp_path / "no_cuda.py"
    script.write_text(
        "from sphflow.api import build_simulation\n"
        "from sphflow.config import ConfigError, NumericsConfig, RunConfig\n"
        "from sphflow.scenes import HydrostaticTank\n"
        "def built(self, config): raise SystemExit('GPU')  # the check passed: this machine has CUDA\n"
        "HydrostaticTank.build = built\n"
        "try:\n"
        "    build_simulation(RunConfig(scene=HydrostaticTank(), numerics=NumericsConfig(dp=0.0125, backend='cuda')))\n"
        "except ConfigError as err:\n"
        "    print(err)\n")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_ENABLE_CUDASIM"}
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=120)
    if out.returncode == 1 and out.stderr.strip().endswith("GPU"):
        pytest.skip("this machine has a CUDA GPU")
    assert out.returncode == 0, out.stdout + out.stderr
    message = out.stdout.strip()
    assert message.startswith("numerics.backend = 'cuda' "), message
    assert "pip install -e '.[cuda]'" in message and "numerics.backend = 'cpu'" in message, message


def test_xsph_epsilon_bool_is_rejected(no_build):
    with pytest.raises(ConfigError, match=r"numerics\.xsph_epsilon = True is out of range"):
        validate(cfg(numerics=NumericsConfig(dp=DP, xsph_epsilon=True)))


@pytest.mark.parametrize("eps", [0.0, 0.5, 1.0, 1])
def test_xsph_epsilon_range_ends_are_allowed(eps, no_build):
    validate(cfg(numerics=NumericsConfig(dp=DP, xsph_epsilon=eps, tensile_correction=True)))


@pytest.mark.parametrize("scene, sound_speed", [
    (DamBreak2D(), 5.0),
    (DamBreak2D(), 23.0),  # just below 10 x sqrt(2 g 2L) = 23.9 m/s
    (DamBreakObstacle(), 20.0),
    (HydrostaticTank(water_depth=1.0), 30.0),  # sqrt(g H) = 3.13 m/s needs c0 >= 31.3
])
def test_sound_speed_too_low_for_flow(scene, sound_speed, no_build):
    config = cfg(scene=scene, fluid=FluidConfig(sound_speed=sound_speed))
    expected_min = 10.0 * scene.max_flow_speed(config)
    assert sound_speed < expected_min
    with pytest.raises(ConfigError) as info:
        validate(config)
    msg = str(info.value)
    assert "sound_speed" in msg
    assert repr(sound_speed) in msg
    assert "10 x" in msg
    assert f"allowed >= {expected_min:.3g}" in msg, msg
    assert scene.name in msg


def test_dam_break_required_sound_speed_is_ten_free_fall_speeds():
    scene = DamBreak2D()
    config = cfg(scene=scene)
    v = math.sqrt(2 * 9.81 * 0.146 * 2.0)
    assert scene.max_flow_speed(config) == pytest.approx(v, rel=1e-12)
    validate(cfg(scene=scene, fluid=FluidConfig(sound_speed=10 * v * 1.001)))


NONFINITE = [
    ("fluid", "rho0"), ("fluid", "gamma"), ("fluid", "sound_speed"), ("fluid", "gravity"),
    ("numerics", "dp"), ("numerics", "coef_h"), ("numerics", "alpha"), ("numerics", "courant"),
    ("numerics", "rho_min_ratio"), ("numerics", "rho_max_ratio"), ("numerics", "xsph_epsilon"),
    ("time", "t_end"), ("time", "output_interval"),
]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("section, key", NONFINITE, ids=[f"{s}.{k}" for s, k in NONFINITE])
def test_non_finite_values_are_rejected(section, key, bad, no_build):
    config = with_overrides(cfg(), {f"{section}.{key}": bad})
    assert getattr(getattr(config, section), key) is bad or math.isnan(getattr(getattr(config, section), key))
    with pytest.raises(ConfigError) as info:
        validate(config)
    msg = str(info.value)
    assert msg.startswith(f"{section}.{key} = "), msg
    assert repr(bad) in msg, msg
    assert "finite" in msg, msg


@pytest.mark.parametrize("bad", [math.nan, math.inf], ids=["nan", "inf"])
@pytest.mark.parametrize("scene, key", [
    (HydrostaticTank(), "width"), (HydrostaticTank(), "water_depth"),
    (DamBreak2D(), "column_width"), (DamBreak2D(), "column_height_ratio"),
])
def test_non_finite_scene_lengths_are_rejected(scene, key, bad, no_build):
    config = with_overrides(cfg(scene=scene), {f"scene.{key}": bad})
    with pytest.raises(ConfigError, match=rf"^scene\.{key} = {bad!r}"):
        validate(config)


def test_non_finite_obstacle_tank_is_rejected(no_build):
    with pytest.raises(ConfigError, match=r"^scene\.tank\[0\] = nan"):
        validate(cfg(scene=DamBreakObstacle(tank=(math.nan, 0.67, 0.4))))


def test_validation_runs_without_building(monkeypatch):
    """validate() never builds particles, even for a valid config."""
    calls = []
    monkeypatch.setattr(HydrostaticTank, "build", lambda self, config: calls.append(1))
    validate(cfg())
    with pytest.raises(ConfigError):
        validate(cfg(numerics=NumericsConfig(dp=0.0)))
    assert calls == []


# ----- scene validation


def test_obstacle_scene_rejects_dims_4(no_build):
    with pytest.raises(ConfigError, match=r"scene\.dims = 4"):
        validate(cfg(scene=DamBreakObstacle(dims=4)))


def test_obstacle_scene_rejects_unresolved_obstacle(no_build):
    with pytest.raises(ConfigError, match=r"scene\.obstacle_size"):
        validate(cfg(scene=DamBreakObstacle(obstacle_size=(0.01, 0.01, 0.45))))


@pytest.mark.parametrize("bad", [math.nan, math.inf], ids=["nan", "inf"])
def test_tank_rejects_non_finite_freeboard(bad, no_build):
    with pytest.raises(ConfigError, match=r"scene\.freeboard"):
        validate(cfg(scene=HydrostaticTank(freeboard=bad)))


# --------------------------------------------------------------------------- identity


def test_run_id_is_12_lowercase_hex():
    rid = run_id(cfg())
    assert re.fullmatch(r"[0-9a-f]{12}", rid), rid


def test_identical_configs_give_identical_ids():
    for scene_cls in (HydrostaticTank, DamBreak2D, DamBreakObstacle):
        a, b = cfg(scene=scene_cls()), cfg(scene=scene_cls())
        assert a is not b
        assert canonical_json(a) == canonical_json(b)
        assert run_id(a) == run_id(b)


def test_different_scenes_give_different_ids():
    ids = {run_id(cfg(scene=cls())) for cls in (HydrostaticTank, DamBreak2D, DamBreakObstacle)}
    assert len(ids) == 3


CHANGES = {
    "fluid.rho0": 999.0,
    "fluid.gamma": 7.5,
    "fluid.sound_speed": 40.0,
    "fluid.gravity": 9.8,
    "numerics.dp": 0.01,
    "numerics.coef_h": 1.3,
    "numerics.alpha": 0.01,
    "numerics.courant": 0.2,
    "numerics.shepard_every": 30,
    "numerics.wall_density_floor": False,
    "numerics.rho_min_ratio": 0.6,
    "numerics.rho_max_ratio": 1.4,
    "numerics.xsph_epsilon": 0.5,
    "numerics.tensile_correction": True,
    "time.t_end": 2.0,
    "time.output_interval": 0.02,
    "time.max_steps": 100,
    "scene.width": 0.2,
    "scene.water_depth": 0.12,
    "scene.dims": 3,
}


@pytest.mark.parametrize("key, value", list(CHANGES.items()), ids=list(CHANGES))
def test_changing_a_physics_or_numerics_value_changes_the_id(key, value):
    base = cfg()
    changed = with_overrides(base, {key: value})
    assert changed != base
    assert run_id(changed) != run_id(base)


def test_small_float_change_above_12_digits_changes_the_id():
    a = cfg(numerics=NumericsConfig(dp=0.0125))
    b = cfg(numerics=NumericsConfig(dp=0.0125000001))
    assert run_id(a) != run_id(b)


def test_output_directory_is_not_part_of_identity():
    a = cfg(output=OutputConfig(directory="results"))
    b = cfg(output=OutputConfig(directory="/tmp/somewhere/else"))
    assert run_id(a) == run_id(b)
    assert canonical_json(a) == canonical_json(b)
    assert "directory" not in canonical_json(a)
    assert "somewhere" not in canonical_json(b)


def test_floats_equal_to_12_significant_digits_give_the_same_id():
    assert 0.1 != 0.1000000000000001
    a = cfg(numerics=NumericsConfig(dp=DP, alpha=0.1))
    b = cfg(numerics=NumericsConfig(dp=DP, alpha=0.1000000000000001))
    assert run_id(a) == run_id(b)
    # arithmetic noise, the usual way such values arise
    c = cfg(numerics=NumericsConfig(dp=DP, courant=0.1 + 0.2))  # 0.30000000000000004
    d = cfg(numerics=NumericsConfig(dp=DP, courant=0.3))
    assert run_id(c) == run_id(d)


def test_canonical_json_is_sorted_compact_and_round_trips():
    for scene_cls in (HydrostaticTank, DamBreak2D, DamBreakObstacle):
        text = canonical_json(cfg(scene=scene_cls()))
        data = json.loads(text)
        assert json.dumps(data, sort_keys=True, separators=(",", ":")) == text
        assert data["schema_version"] == SCHEMA_VERSION
        assert '"schema_version"' in text
        assert data["scene"]["name"] == scene_cls.name
        assert set(data) == {"schema_version", "scene", "fluid", "numerics", "time"}
        assert " " not in text.replace(scene_cls.name, "")


# Fields added after run files were kept (config.OMITTED_AT_DEFAULT): XSPH and the tensile
# correction change the physics, so a value other than the default is part of the identity.
ADDED = {"xsph_epsilon": 0.5, "tensile_correction": True}


def test_fields_added_later_leave_the_identity_at_their_default_only():
    base = cfg()
    for key in ADDED:
        assert key not in canonical_json(base) and key not in identity_dict(base)["numerics"]
        # the saved parameters and the study axes (sweep.study_axes) see every field
        assert key in to_dict(base)["numerics"] and key in to_dict(base, include_output=False)["numerics"]
    # spellings of the default are the default
    same = cfg(numerics=NumericsConfig(dp=DP, xsph_epsilon=0, tensile_correction=False))
    assert run_id(same) == run_id(base) and canonical_json(same) == canonical_json(base)
    assert run_id(cfg(numerics=NumericsConfig(dp=DP, xsph_epsilon=-0.0))) == run_id(base)
    ids = {run_id(base)}
    for key, value in ADDED.items():
        changed = with_overrides(base, {f"numerics.{key}": value})
        assert json.loads(canonical_json(changed))["numerics"][key] == value
        ids.add(run_id(changed))
    ids.add(run_id(with_overrides(base, {f"numerics.{k}": v for k, v in ADDED.items()})))
    assert len(ids) == len(ADDED) + 2


def test_the_backend_is_provenance_not_identity():
    """A run file does not depend on the backend except in its provenance (issue 22): the same
    configuration on the GPU has the CPU run's run_id, and the saved parameters say which ran."""
    base = cfg()
    on_gpu = with_overrides(base, {"numerics.backend": "cuda"})
    assert run_id(on_gpu) == run_id(base) and "backend" not in identity_dict(on_gpu)["numerics"]
    assert to_dict(on_gpu)["numerics"]["backend"] == "cuda" and to_dict(base)["numerics"]["backend"] == "cpu"


def test_saved_parameters_with_the_added_fields_rebuild_the_same_run():
    for numerics in (NumericsConfig(dp=DP), NumericsConfig(dp=DP, **ADDED)):
        config = cfg(numerics=numerics)
        rebuilt = config_from_mapping(json.loads(json.dumps(to_dict(config))))
        assert rebuilt.numerics == numerics and run_id(rebuilt) == run_id(config)


KEPT_STUDIES = ("sensitivity_dp", "sensitivity_dp_delta_z_1p5dp", "sensitivity_dp_delta_z_2dp", "scene_length_7mm")
KEPT_RUNS = sorted(path for study in KEPT_STUDIES
                   for path in (Path(__file__).resolve().parents[1] / "results" / study / "runs").glob("*.nc"))


@pytest.mark.skipif(not KEPT_RUNS, reason="no kept sensitivity_dp run files in this checkout")
@pytest.mark.parametrize("path", KEPT_RUNS, ids=[p.stem for p in KEPT_RUNS])
def test_kept_runs_keep_their_run_id(path):
    """A kept run's saved parameters, read by this code (new fields at their defaults), still hash
    to the run_id the file is named and labelled by: its identity is the one it was saved with."""
    with netCDF4.Dataset(path) as nc:
        parameters, rid = json.loads(nc.getncattr("parameters")), str(nc.getncattr("run_id"))
    config = config_from_mapping(parameters, str(path))
    assert config.numerics.xsph_epsilon == 0.0 and config.numerics.tensile_correction is False
    assert config.numerics.backend == "cpu"
    assert rid == path.stem
    assert run_id(config) == rid
    # the saved parameters are the full record (to_dict); the identity leaves out the options
    # added later at their default and the provenance-only fields (numerics.backend)
    provenance = {f.name for f in dataclasses.fields(config.numerics) if f.metadata.get("identity") == PROVENANCE_ONLY["identity"]}
    saved = {k: v for k, v in parameters["numerics"].items() if k not in ADDED and k not in provenance}
    assert identity_dict(config)["numerics"] == saved


def test_key_order_of_overrides_does_not_matter():
    base = cfg()
    o1 = {"numerics.alpha": 0.05, "fluid.gravity": 9.80665, "time.t_end": 0.5}
    o2 = dict(reversed(list(o1.items())))
    assert list(o1) != list(o2)
    assert run_id(with_overrides(base, o1)) == run_id(with_overrides(base, o2))


def test_mapping_key_order_does_not_matter():
    a = dataclass_from_mapping(NumericsConfig, {"dp": DP, "alpha": 0.1, "courant": 0.25}, "numerics")
    b = dataclass_from_mapping(NumericsConfig, {"courant": 0.25, "alpha": 0.1, "dp": DP}, "numerics")
    assert run_id(cfg(numerics=a)) == run_id(cfg(numerics=b))


def test_tuple_and_list_scene_values_give_the_same_id():
    a = cfg(scene=DamBreakObstacle(tank=(1.6, 0.67, 0.4)))
    b = cfg(scene=DamBreakObstacle(tank=[1.6, 0.67, 0.4]))
    assert run_id(a) == run_id(b)


def test_int_and_float_spelling_of_a_float_field_give_the_same_id():
    a = cfg(fluid=FluidConfig(rho0=1000))
    b = cfg(fluid=FluidConfig(rho0=1000.0))
    assert run_id(a) == run_id(b)


# --------------------------------------------------------------------------- overrides


def test_override_applies_and_leaves_original_untouched():
    base = cfg()
    new = with_overrides(base, {"numerics.alpha": 0.1})
    assert new.numerics.alpha == 0.1
    assert base.numerics.alpha == 0.0
    assert new.numerics.dp == base.numerics.dp
    assert new.fluid == base.fluid and new.time == base.time and new.scene == base.scene
    validate(new)


def test_override_of_scene_and_output():
    new = with_overrides(cfg(), {"scene.width": 0.2, "output.directory": "elsewhere"})
    assert new.scene == HydrostaticTank(width=0.2)
    assert new.output.directory == "elsewhere"


def test_override_int_for_float_is_coerced():
    new = with_overrides(cfg(), {"fluid.rho0": 998})
    assert new.fluid.rho0 == 998.0 and isinstance(new.fluid.rho0, float)


@pytest.mark.parametrize("dotted, named", [
    ("physics.alpha", "physics.alpha"),
    ("numerics", "numerics"),
    ("numerics.", "numerics."),
])
def test_override_unknown_section_is_rejected(dotted, named):
    with pytest.raises(ConfigError) as info:
        with_overrides(cfg(), {dotted: 0.1})
    msg = str(info.value)
    assert repr(named) in msg, msg
    for section in ("scene", "fluid", "numerics", "time", "output"):
        assert section in msg


def test_override_unknown_key_is_rejected():
    with pytest.raises(ConfigError) as info:
        with_overrides(cfg(), {"numerics.alfa": 0.1})
    msg = str(info.value)
    assert "'alfa'" in msg and "numerics" in msg
    assert "alpha" in msg  # the known keys are listed


def test_override_unknown_scene_key_is_rejected():
    with pytest.raises(ConfigError, match="'column_width'"):
        with_overrides(cfg(), {"scene.column_width": 0.1})  # a DamBreak2D key on a tank


@pytest.mark.parametrize("dotted, value", [
    ("numerics.shepard_every", "x"),
    ("numerics.shepard_every", 3.5),
    ("numerics.shepard_every", True),
    ("numerics.alpha", "0.1"),
    ("numerics.dp", None),
    ("numerics.wall_density_floor", 1),
    ("output.directory", 3),
    ("scene.width", False),
])
def test_override_wrong_type_is_rejected(dotted, value):
    with pytest.raises(ConfigError) as info:
        with_overrides(cfg(), {dotted: value})
    msg = str(info.value)
    assert msg.startswith(f"{dotted} = {value!r}"), msg
    assert "wrong type" in msg


# --------------------------------------------------------------------------- from mapping


def test_dataclass_from_mapping_builds_and_coerces():
    n = dataclass_from_mapping(NumericsConfig, {"dp": 0.01, "alpha": 0, "shepard_every": 20}, "numerics")
    assert n == NumericsConfig(dp=0.01, alpha=0.0, shepard_every=20)
    assert isinstance(n.alpha, float)
    assert dataclass_from_mapping(NumericsConfig, {}, "numerics") == NumericsConfig()


def test_dataclass_from_mapping_rejects_unknown_key():
    with pytest.raises(ConfigError) as info:
        dataclass_from_mapping(NumericsConfig, {"dp": 0.01, "viscosity": 0.1}, "numerics")
    msg = str(info.value)
    assert msg.startswith("numerics:"), msg
    assert "'viscosity'" in msg
    known = ["alpha", "backend", "coef_h", "courant", "dp", "rho_max_ratio", "rho_min_ratio", "shepard_every",
             "tensile_correction", "wall_density_floor", "xsph_epsilon"]
    assert "known keys: " + ", ".join(known) in msg, msg


@pytest.mark.parametrize("key, value, expected", [
    ("shepard_every", "35", "integer"),
    ("shepard_every", 35.0, "integer"),
    ("shepard_every", False, "integer"),
    ("dp", "0.01", "number"),
    ("dp", True, "number"),
    ("dp", [0.01], "number"),
    ("wall_density_floor", "true", "true or false"),
    ("wall_density_floor", 0, "true or false"),
])
def test_dataclass_from_mapping_rejects_wrong_type(key, value, expected):
    with pytest.raises(ConfigError) as info:
        dataclass_from_mapping(NumericsConfig, {key: value}, "numerics")
    msg = str(info.value)
    assert msg.startswith(f"numerics.{key} = {value!r}"), msg
    assert "wrong type" in msg and expected in msg, msg


def test_dataclass_from_mapping_other_sections():
    assert dataclass_from_mapping(FluidConfig, {"rho0": 998}, "fluid").rho0 == 998.0
    assert dataclass_from_mapping(TimeConfig, {"max_steps": 10}, "time").max_steps == 10
    assert dataclass_from_mapping(OutputConfig, {"directory": "x"}, "output").directory == "x"
    assert dataclass_from_mapping(HydrostaticTank, {"dims": 3}, "scene") == HydrostaticTank(dims=3)
    with pytest.raises(ConfigError, match=r"^time\.max_steps = 1\.5"):
        dataclass_from_mapping(TimeConfig, {"max_steps": 1.5}, "time")


def test_one_range_check_names_the_parameter_its_value_and_what_is_allowed():
    """sphflow.config.check_range: the type (a bool is no number; integer=True wants an int) and the
    range in one message shape, with the value's unit and a context where given."""
    from sphflow.config import check_range, out_of_range
    from sphflow.study.spec import StudyError

    check_range("numerics.alpha", 0.1, lambda v: v >= 0, ">= 0")
    for bad in (True, math.nan, math.inf, "1", None, -1.0):
        with pytest.raises(ConfigError, match=rf"^numerics\.alpha = {re.escape(repr(bad))} is out of range: allowed >= 0$"):
            check_range("numerics.alpha", bad, lambda v: v >= 0, ">= 0")
    with pytest.raises(ConfigError, match=r"^scene\.copies = 1\.0 is out of range: allowed an integer >= 1$"):
        check_range("scene.copies", 1.0, lambda v: v >= 1, "an integer >= 1", integer=True)
    with pytest.raises(StudyError, match=r"^time\.t_end = 0\.5 s is out of range for scene 'x': allowed >= 1 s$"):
        check_range("time.t_end", 0.5, lambda v: v >= 1, ">= 1 s", unit="s", context="for scene 'x'", error=StudyError)
    assert str(out_of_range("scene.inflow_mode", "up", "'recycle' or 'preload'")) == \
        "scene.inflow_mode = 'up' is out of range: allowed 'recycle' or 'preload'"
