"""One documented tree of run parameters, validated in one place.

Every run is described by a :class:`RunConfig`: the scene (a frozen dataclass defined by
its scene module), the fluid, the numerics, the simulated time and the output location.
Defaults follow the reference paper (Rosić et al., Journal of Hydrodynamics,
doi:10.1016/S1001-6058(16)60744-8; sphflow.report.figures.REFERENCE_PAPER): Tait EOS with
gamma = 7 and rho0 = 1000 kg/m^3, speed of sound about 30 m/s, Courant number 0.3, Shepard filter every
35 steps, h = dp (coef_h = 1), cubic-spline kernel with support 2h.

:func:`validate` rejects bad values before any compute, naming the parameter, its value
and the allowed range. :func:`canonical_json` and :func:`run_id` give a content address
that depends on the physics and numerics only (never on names, order or output paths).
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field, fields, is_dataclass, replace
from types import MappingProxyType
from typing import Any, Callable, Mapping

#: Bumped whenever the meaning of a parameter changes, so that old run_ids do not collide.
SCHEMA_VERSION = 1

#: Field metadata of a parameter added after run files were kept (results/*/runs, named by
#: run_id): while it holds its default it is left out of :func:`identity_dict`, so of
#: :func:`canonical_json` and :func:`run_id`, and every run made before the parameter existed,
#: which ran as its default does, keeps its id. :func:`to_dict` (the saved parameters, the
#: study axes) always lists it.
OMITTED_AT_DEFAULT = MappingProxyType({"identity": "omitted at its default"})
#: Field metadata: never part of a run's identity (provenance only: where it ran, not what it is).
PROVENANCE_ONLY = MappingProxyType({"identity": "never"})


class ConfigError(ValueError):
    """A configuration value is invalid; the message names parameter, value and range."""


@dataclass(frozen=True)
class FluidConfig:
    """Weakly compressible water (the paper's Eq. 5)."""

    rho0: float = 1000.0
    """Reference density at the free surface [kg/m^3]."""
    gamma: float = 7.0
    """Polytropic exponent of Tait's equation [1]."""
    sound_speed: float = 30.0
    """Artificial speed of sound c0 at rho0 [m/s]; the reference paper uses about 30 m/s."""
    gravity: float = 9.81
    """Magnitude of gravity, acting along -z [m/s^2]."""

    @property
    def tait_b(self) -> float:
        """B = c0^2 rho0 / gamma [Pa] (the paper's Eq. 5)."""
        return self.sound_speed**2 * self.rho0 / self.gamma


@dataclass(frozen=True)
class NumericsConfig:
    """Discretisation and the numerical method (the paper's section 1)."""

    dp: float = 0.0045
    """Initial particle spacing Delta p0 [m]; the resolution knob (reference paper: 4.5 mm calibrated)."""
    coef_h: float = 1.0
    """Smoothing length h = coef_h * dp; kernel support is 2h (reference paper: h = dp)."""
    alpha: float = 0.0
    """Monaghan artificial-viscosity coefficient (the paper's Eq. 3); the reference paper's best is 0."""
    courant: float = 0.3
    """Courant number of the variable time step (reference paper: 0.3)."""
    shepard_every: int = 35
    """Apply the Shepard density filter (the paper's Eqs. 6-7) every N steps; 0 switches it off."""
    wall_density_floor: bool = True
    """Keep wall-particle density >= rho0, as DualSPHysics does, so walls never attract fluid."""
    rho_min_ratio: float = 0.7
    """Fluid whose density falls below this fraction of rho0 is taken out of the run."""
    rho_max_ratio: float = 1.3
    """Fluid whose density rises above this fraction of rho0 is taken out of the run."""
    xsph_epsilon: float = field(default=0.0, metadata=OMITTED_AT_DEFAULT)
    """XSPH factor eps in [0, 1] (Monaghan 1989); 0 = off, the reference paper's text names no XSPH, while
    the DualSPHysics it ran used 0.5 by default. Fluid moves with v_i + eps sum_j (m_j / rho_ij)
    (v_j - v_i) W_ij, rho_ij = (rho_i + rho_j)/2, over fluid neighbours j only (not walls or
    buffer particles); the momentum keeps v. Applied to the positions in the predictor and the
    corrector, and so in the final stage (sphflow.sph.integrator)."""
    tensile_correction: bool = field(default=False, metadata=OMITTED_AT_DEFAULT)
    """Monaghan's (2000) tensile correction: R_ij (W_ij / W(dp))^4 added to the pressure term of
    the momentum equation, R_ij = R_i + R_j, R_i = 0.2 |P_i|/rho_i^2 where P_i < 0 and
    0.01 P_i/rho_i^2 where P_i > 0, as the DualSPHysics of the reference paper's time applied it with the
    cubic spline; false = off (the reference paper's text does not name it). Keeps fluid under tension
    from clumping into pairs (sphflow.sph.equations)."""
    backend: str = field(default="cpu", metadata=PROVENANCE_ONLY)
    """Where the time steps run: "cpu" (numba on the CPU cores) or "cuda" (one NVIDIA GPU through
    the numba-cuda package, the optional extra ``pip install -e '.[cuda]'``; see
    sphflow.sph.cuda_backend). Same state layout, equations, scenes, probes and run files; the two
    differ only in floating-point summation order, so the backend is provenance, not identity: a
    run has the same run_id on either (the resolved configuration saved with it says which ran it).
    Whether CUDA is there is checked when the run is built (:func:`check_backend`), not here, so
    that a study can be validated on a machine without the GPU its runs will have."""

    @property
    def h(self) -> float:
        """Smoothing length [m]."""
        return self.coef_h * self.dp


@dataclass(frozen=True)
class TimeConfig:
    """How long to simulate and how often to sample."""

    t_end: float = 1.0
    """Simulated time [s]."""
    output_interval: float = 0.01
    """Interval between samples of the run's probes [s]."""
    max_steps: int = 0
    """Stop after this many steps even before t_end; 0 = no limit."""
    stop_when_steady: bool = True
    """End the run once the probes are stationary (conduit scenes), at t >= min_time."""
    min_time: float = 0.5
    """Earliest time a run may stop as steady [s]; covers the spin-up."""
    steady_window: float = 0.2
    """Length of each of the two windows whose probe means must agree [s]."""
    steady_tolerance_dp: float = 1.0
    """Agreement tolerance of window means, in units of dp [1]: a wall elevation is the highest
    particle of a band, so it moves in steps of about dp and its mean is known to about that."""
    steady_noise_z: float = 2.0
    """Allowance for a signal's own fluctuation [1]: window means also agree when they differ by
    less than this many standard errors of their difference (0 = the dp tolerance alone). A
    helical wave keeps the inner-wall elevation swinging by several dp at fine spacings, so a
    fixed tolerance in dp would never call such a flow steady."""


@dataclass(frozen=True)
class OutputConfig:
    """Where results go. Not part of the run's identity (excluded from run_id)."""

    directory: str = "results"
    """Folder that receives run files [path]."""
    vtk_snapshots: bool = False
    """Write particle snapshots for ParaView (.vtu series with a .pvd index) next to the run file."""
    vtk_interval: float = 0.05
    """Interval between particle snapshots [s]."""


@dataclass(frozen=True)
class RunConfig:
    """Everything one run needs. ``scene`` is a scene dataclass (see sphflow.scenes)."""

    scene: Any
    fluid: FluidConfig = field(default_factory=FluidConfig)
    numerics: NumericsConfig = field(default_factory=NumericsConfig)
    time: TimeConfig = field(default_factory=TimeConfig)
    output: OutputConfig = field(default_factory=OutputConfig)


# --------------------------------------------------------------------------- validation


def out_of_range(name: str, value, allowed: str, *, unit: str = "", context: str = "",
                 error: type[ConfigError] | None = None) -> ConfigError:
    """The project's error for a bad value, to raise: ``NAME = VALUE[ UNIT] is out of
    range[ CONTEXT]: allowed ALLOWED`` (``context`` such as "for scene 'pipe_bend'"), as
    ``error`` (:class:`ConfigError` or a subclass; ConfigError by default)."""
    shown = f"{value!r} {unit}" if unit else repr(value)
    where = f" {context}" if context else ""
    return (error or ConfigError)(f"{name} = {shown} is out of range{where}: allowed {allowed}")


def is_number(value, integer: bool = False) -> bool:
    """Whether ``value`` is a number a parameter may hold: an int or float (an int only, when
    ``integer``); a bool never is one, though Python counts it as an int."""
    return isinstance(value, int if integer else (int, float)) and not isinstance(value, bool)


def check_range(name: str, value, ok: Callable[[Any], bool] | None, allowed: str, *, integer: bool = False,
                unit: str = "", context: str = "", error: type[ConfigError] | None = None) -> None:
    """Raise :func:`out_of_range` unless ``value`` is a number (a bool never is; an ``int`` when
    ``integer``, else a finite int or float) and ``ok(value)`` holds (``ok`` None: any such
    number). The one check of a parameter's type and range behind the "is out of range:
    allowed" messages."""
    number = is_number(value, integer) and (integer or math.isfinite(value))
    if not number or (ok is not None and not ok(value)):
        raise out_of_range(name, value, allowed, unit=unit, context=context, error=error)


#: Safety checks a caller may let pass on purpose (the stability study probes where the
#: method breaks); the parameter must still be physically meaningful (c0 > 0).
UNSAFE_CHECKS = ("fluid.sound_speed",)


def validate(config: RunConfig, allow_unsafe=()) -> RunConfig:
    """Check every parameter; raise :class:`ConfigError` on the first bad one.

    ``allow_unsafe`` names safety checks from :data:`UNSAFE_CHECKS` to let pass; today only
    ``"fluid.sound_speed"``, the rule c0 >= 10 x the expected flow speed. Returns the config
    unchanged so that calls can be chained.
    """
    unknown = [name for name in allow_unsafe if name not in UNSAFE_CHECKS]
    if unknown:
        raise ConfigError(f"allow_unsafe = {list(allow_unsafe)!r}: {', '.join(unknown)} cannot be let pass "
                          f"(it is not an optional safety check); allowed: {', '.join(UNSAFE_CHECKS)}")
    f, n, t = config.fluid, config.numerics, config.time
    for group, obj in (("fluid", f), ("numerics", n), ("time", t)):
        for fld in fields(obj):
            value = getattr(obj, fld.name)
            name = f"{group}.{fld.name}"
            if fld.type == "float":
                check_range(name, value, None, "a finite number")
            elif fld.type == "bool" and not isinstance(value, bool):
                raise ConfigError(f"{name} = {value!r} has the wrong type: allowed true or false")
    check_range("fluid.rho0", f.rho0, lambda v: v > 0, "> 0 kg/m^3")
    check_range("fluid.gamma", f.gamma, lambda v: v > 1, "> 1")
    check_range("fluid.sound_speed", f.sound_speed, lambda v: v > 0, "> 0 m/s")
    check_range("fluid.gravity", f.gravity, lambda v: v >= 0, ">= 0 m/s^2")
    check_range("numerics.dp", n.dp, lambda v: v > 0, "> 0 m")
    check_range("numerics.coef_h", n.coef_h, lambda v: 0.5 <= v <= 3.0, "[0.5, 3]")
    check_range("numerics.alpha", n.alpha, lambda v: v >= 0, ">= 0")
    check_range("numerics.courant", n.courant, lambda v: 0 < v < 1, "(0, 1)")
    check_range("numerics.shepard_every", n.shepard_every, lambda v: v >= 0, "an integer >= 0 (0 = off)", integer=True)
    check_range("numerics.rho_min_ratio", n.rho_min_ratio, lambda v: 0 < v < 1, "(0, 1)")
    check_range("numerics.rho_max_ratio", n.rho_max_ratio, lambda v: 1 < v < 10, "(1, 10)")
    if n.backend not in BACKENDS:
        raise out_of_range("numerics.backend", n.backend, " or ".join(repr(b) for b in BACKENDS))
    check_range("numerics.xsph_epsilon", n.xsph_epsilon, lambda v: 0 <= v <= 1, "[0, 1] (0 = off)")
    check_range("time.t_end", t.t_end, lambda v: v > 0, "> 0 s")
    check_range("time.output_interval", t.output_interval, lambda v: 0 < v <= t.t_end, f"(0, t_end = {t.t_end}] s")
    check_range("time.min_time", t.min_time, lambda v: v >= 0, ">= 0 s (a value past t_end never stops early)")
    check_range("time.steady_window", t.steady_window, lambda v: v > 0,
                "> 0 s (a window shorter than output_interval holds one sample)")
    check_range("time.steady_tolerance_dp", t.steady_tolerance_dp, lambda v: v > 0, "> 0")
    check_range("time.steady_noise_z", t.steady_noise_z, lambda v: 0 <= v <= 5, "[0, 5]")
    o = config.output
    if not isinstance(o.vtk_snapshots, bool):
        raise ConfigError(f"output.vtk_snapshots = {o.vtk_snapshots!r} has the wrong type: allowed true or false")
    check_range("output.vtk_interval", o.vtk_interval, None, "a finite number")
    check_range("output.vtk_interval", o.vtk_interval, lambda v: v > 0, "> 0 s")
    check_range("time.max_steps", t.max_steps, lambda v: v >= 0, "an integer >= 0", integer=True)

    scene = config.scene
    scene.validate(config)
    speed = scene.max_flow_speed(config)
    if f.sound_speed < 10.0 * speed and "fluid.sound_speed" not in allow_unsafe:
        raise ConfigError(
            f"fluid.sound_speed = {f.sound_speed!r} m/s is too low for scene {scene.name!r}: its expected "
            f"maximum flow speed is {speed:.3g} m/s and weak compressibility needs c0 >= 10 x that, "
            f"i.e. allowed >= {10.0 * speed:.3g} m/s"
        )
    return config


#: The values of numerics.backend.
BACKENDS = ("cpu", "cuda")

#: How to get the CUDA backend, for the messages of :func:`check_backend`.
CUDA_INSTALL = "pip install -e '.[cuda]' (the numba-cuda package) on a machine with an NVIDIA GPU and driver"


def check_backend(numerics: NumericsConfig) -> None:
    """Raise :class:`ConfigError` if ``numerics.backend`` cannot run on this machine.

    For "cuda": the numba-cuda package must be installed and numba must see a CUDA GPU, or run
    its CUDA simulator (environment variable NUMBA_ENABLE_CUDASIM=1, slow, for tests). Called
    before a scene is built (sphflow.api.build_simulation) and by the Simulation itself.
    """
    if numerics.backend != "cuda":
        return
    import importlib.util

    if importlib.util.find_spec("numba_cuda") is None:
        raise ConfigError(f"numerics.backend = 'cuda' needs the numba-cuda package, which is not installed: "
                          f"{CUDA_INSTALL}; or use numerics.backend = 'cpu'")
    try:
        from numba import cuda

        found = cuda.is_available()
        why = "numba.cuda.is_available() is False"
    except Exception as err:  # a broken driver or toolkit install raises instead of answering
        found, why = False, f"{type(err).__name__}: {err}"
    if not found:
        raise ConfigError(f"numerics.backend = 'cuda' finds no usable CUDA GPU on this machine ({why}): "
                          f"run it where `python -c 'from numba import cuda; cuda.detect()'` lists a GPU, "
                          f"after {CUDA_INSTALL}; or use numerics.backend = 'cpu'")


# --------------------------------------------------------------------------- identity


def _normalise(value, declared: str | None = None, identity: bool = False):
    """Make a value JSON-canonical: floats to 12 significant digits, tuples to lists.

    ``declared`` is the dataclass field's type: a whole number in a float field becomes a
    float and an integral float in an int field an int, so 1000 and 1000.0 hash alike.
    ``identity`` leaves out the dataclass fields marked :data:`OMITTED_AT_DEFAULT` whose
    canonical value is their default's.
    """
    if declared == "float" and is_number(value, integer=True):
        value = float(value)
    if declared == "int" and isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            return repr(value)
        return float(f"{value:.12g}") + 0.0  # + 0.0 turns -0.0 into 0.0
    if isinstance(value, Mapping):
        return {str(k): _normalise(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_normalise(v) for v in value]
    if is_dataclass(value):
        out = {}
        for fld in fields(value):
            item = _normalise(getattr(value, fld.name), fld.type)
            if identity and (fld.metadata.get("identity") == PROVENANCE_ONLY["identity"] or (
                    fld.metadata.get("identity") == OMITTED_AT_DEFAULT["identity"]
                    and item == _normalise(fld.default, fld.type))):
                continue
            out[fld.name] = item
        return out
    raise TypeError(f"cannot put {type(value).__name__} into a canonical configuration")


def to_dict(config: RunConfig, include_output: bool = True) -> dict:
    """The fully resolved configuration as plain data (what is saved with every run)."""
    return _as_data(config, include_output, identity=False)


def flatten(tree: Mapping, prefix: str = "") -> dict[str, Any]:
    """``{"numerics": {"alpha": 0}}`` -> ``{"numerics.alpha": 0}``: the dotted names of a nested
    configuration (:func:`to_dict`, a run file's ``parameters``, a TOML table); lists stay values."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        dotted = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, Mapping):
            flat.update(flatten(value, dotted))
        else:
            flat[dotted] = value
    return flat


def identity_dict(config: RunConfig) -> dict:
    """What defines the run: :func:`to_dict` without the output section, and without the fields
    marked :data:`OMITTED_AT_DEFAULT` that hold their default."""
    return _as_data(config, include_output=False, identity=True)


def _as_data(config: RunConfig, include_output: bool, identity: bool) -> dict:
    d = {
        "schema_version": SCHEMA_VERSION,
        "scene": {"name": config.scene.name, **_normalise(config.scene, identity=identity)},
        "fluid": _normalise(config.fluid, identity=identity),
        "numerics": _normalise(config.numerics, identity=identity),
        "time": _normalise(config.time, identity=identity),
    }
    if include_output:
        d["output"] = _normalise(config.output)
    return d


def canonical_json(config: RunConfig) -> str:
    """Sorted-key, whitespace-free JSON of everything that defines the run (:func:`identity_dict`)."""
    return json.dumps(identity_dict(config), sort_keys=True, separators=(",", ":"))


def run_id(config: RunConfig) -> str:
    """First 12 hex digits of the sha256 of :func:`canonical_json`."""
    return hashlib.sha256(canonical_json(config).encode()).hexdigest()[:12]


# --------------------------------------------------------------------------- building from data


def dataclass_from_mapping(cls, data: Mapping, where: str):
    """Build a frozen dataclass from a mapping, rejecting unknown keys and wrong types."""
    known = {fld.name: fld for fld in fields(cls)}
    kwargs = {}
    for key, value in data.items():
        if key not in known:
            raise ConfigError(f"{where}: unknown key {key!r}; known keys: {', '.join(sorted(known))}")
        kwargs[key] = _coerce(value, known[key].type, f"{where}.{key}")
    return cls(**kwargs)


def _coerce(value, type_name, where: str):
    type_name = type_name if isinstance(type_name, str) else getattr(type_name, "__name__", str(type_name))
    if type_name == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"{where} = {value!r} has the wrong type: expected true or false")
        return value
    if type_name == "int":
        if not is_number(value, integer=True):
            raise ConfigError(f"{where} = {value!r} has the wrong type: expected an integer")
        return value
    if type_name == "float":
        if not is_number(value):
            raise ConfigError(f"{where} = {value!r} has the wrong type: expected a number")
        return float(value)
    if type_name == "str":
        if not isinstance(value, str):
            raise ConfigError(f"{where} = {value!r} has the wrong type: expected a string")
        return value
    return value


def with_overrides(config: RunConfig, overrides: Mapping[str, Any]) -> RunConfig:
    """Return a copy with ``{"numerics.alpha": 0.1, "scene.width": 0.2}`` style overrides applied."""
    groups = {fld.name: getattr(config, fld.name) for fld in fields(config)}
    for dotted, value in overrides.items():
        group, _, key = dotted.partition(".")
        if group not in groups or not key:
            raise ConfigError(f"override {dotted!r}: expected SECTION.KEY with SECTION one of {', '.join(groups)}")
        obj = groups[group]
        known = {fld.name: fld for fld in fields(obj)}
        if key not in known:
            raise ConfigError(f"override {dotted!r}: unknown key {key!r} in [{group}]; known: {', '.join(sorted(known))}")
        groups[group] = replace(obj, **{key: _coerce(value, known[key].type, dotted)})
    return RunConfig(**groups)


__all__ = [
    "SCHEMA_VERSION",
    "ConfigError",
    "FluidConfig",
    "NumericsConfig",
    "TimeConfig",
    "OutputConfig",
    "RunConfig",
    "validate",
    "out_of_range",
    "is_number",
    "check_range",
    "UNSAFE_CHECKS",
    "BACKENDS",
    "check_backend",
    "to_dict",
    "flatten",
    "identity_dict",
    "canonical_json",
    "run_id",
    "dataclass_from_mapping",
    "with_overrides",
]
