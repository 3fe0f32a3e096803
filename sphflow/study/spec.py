"""Study files: one TOML file that says which runs a study is made of, read like a methods section.

A study starts from one scene file, applies study-wide changes, and then lists its runs as
grids (cartesian products), explicit cases and, optionally, an adaptive onset search. Every
run is a :class:`RunSpec` whose identity is :func:`sphflow.config.run_id` of its resolved
configuration, so names and the order of the file never change which results are reused.

Format
------
::

    [study]
    name = "sensitivity_alpha"          # folder name under results/ (default: the file's stem)
    title = "Sensitivity of the calibration case to artificial viscosity"
    description = "Why the study exists and what it compares (free text)."
    scene = "scenes/calibration_helical.toml"   # base scene file, relative to this file
    allow_unsafe = []                    # opt-in to named safety checks, see below
    retries = 2                          # re-tries of a run after an infrastructure failure

    # Study-wide changes to the base scene: the same tables as a scene file
    # ([scene], [fluid], [numerics], [time]); [output] is decided by the sweep.
    [numerics]
    dp = 0.0045

    # A grid: the cartesian product of every listed parameter (last one varies fastest).
    # Keys are SECTION.KEY paths, values non-empty lists. [grid] for one grid, [[grid]] for
    # several; ``name`` prefixes the case labels (default "grid", or "grid1", "grid2", ...).
    [[grid]]
    name = "alpha"
    numerics.alpha = [0.0, 0.01, 0.1, 0.2]

    # Explicit cases: a name and the parameters that differ. ``scene_file`` starts the case
    # from another scene file (study-wide changes still apply on top of it).
    [[case]]
    name = "no_shepard"
    numerics.shepard_every = 0

    # Adaptive onset search (see sphflow.study.onset): for each h0/D, bracket and bisect Fr0
    # between no_turning and helical. Needs a pipe-bend scene (fields h0_over_D, froude,
    # diameter, bend_radius, deflection_deg).
    [onset]
    name = "onset"              # prefix of the probes' case labels
    h0_over_D = [0.3, 0.4, 0.5, 0.6, 0.7, 0.8]
    tolerance = 0.05            # stop when the bracket is this narrow in Fr0
    max_runs = 10               # probes per h0/D at most
    bracket_half_width = 0.4    # first bracket: screening estimate +- this
    widen_factor = 2.0          # how much a bracket that missed the onset grows
    froude_min = 1.1            # probes stay within [froude_min, froude_max]
    froude_max = 4.0

The first bracket of every h0/D is validated when the file is read; a later probe (a widened
bracket) is validated when the search reaches it, and one that is not a valid run (for
example too fast for the speed of sound) ends that h0/D's search with the reason.

Case labels are ``GRIDNAME/key=value,key=value`` for grid runs (the last part of each
parameter path), the ``name`` for cases and ``ONSETNAME/h0_over_D=...,froude=...`` for onset
probes; ``sphflow sweep --match`` selects on them.

Changes are applied in this order: scene file, study-wide tables, then the grid's or case's
own values. Every run is validated with :func:`sphflow.config.validate` when the file is
read, before any compute; errors name the file, the table or case, the key and the problem.
Two runs with the same run_id (the same physics under two names) are an error naming both.
The same run in two studies is computed once: a sweep copies it from the other study's folder
(sphflow.study.resume).

Unsafe probes
-------------
Validation rejects configurations that are known to be numerically unsafe, such as a speed
of sound below ten times the expected flow speed. A stability study needs exactly those runs,
so ``allow_unsafe = ["fluid.sound_speed"]`` (in [study], a [[grid]] or a [[case]]) lets the
named check pass for those runs only; every other check still applies. The list travels with
the run to the run function (keyword ``allow_unsafe``), which must accept it; it is not part
of the run's identity. See :func:`sphflow.config.validate`.
"""

from __future__ import annotations

import fnmatch
import itertools
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from ..config import ConfigError, RunConfig, check_range, flatten, is_number, run_id, validate, with_overrides
from ..scenefile import load_scene_file
from ..scenes.conduit import run_time_needed
from .onset import OnsetSettings, searches_for

#: Tables that may change run parameters (same names as in a scene file).
PARAMETER_SECTIONS = ("scene", "fluid", "numerics", "time")

_STUDY_KEYS = {
    "name": "a folder name of letters, digits, '_', '-' or '.'",
    "title": "a string",
    "description": "a string",
    "scene": "a string (path of a scene file relative to the study file)",
    "allow_unsafe": "a list of parameter names",
    "retries": "an integer >= 0",
}
_TOP_TABLES = ("study", *PARAMETER_SECTIONS, "grid", "case", "onset")
_NAME_RE = re.compile(r"^[A-Za-z0-9_.-]+$")


class StudyError(ConfigError):
    """A study file is wrong; the message names the file, the key and the problem."""


@dataclass(frozen=True)
class RunSpec:
    """One run of a study: its label, its validated configuration and its content address."""

    label: str
    config: RunConfig
    run_id: str
    params: dict = field(default_factory=dict)
    """The parameters this run sets on top of the base (dotted path -> value)."""
    allow_unsafe: tuple[str, ...] = ()


@dataclass(frozen=True)
class Study:
    """A study file, read and validated: its runs and, optionally, its onset search."""

    name: str
    path: Path
    title: str
    description: str
    base: RunConfig
    """The base scene with the study-wide changes: what onset probes start from."""
    runs: tuple[RunSpec, ...]
    axes: tuple[str, ...]
    """Swept parameters in the order the file names them (the study file's coordinates)."""
    onset: OnsetSettings | None = None
    allow_unsafe: tuple[str, ...] = ()
    retries: int = 2

    def onset_probe(self, h0_over_D: float, froude: float) -> RunSpec:
        """The run that measures the flow class at one (h0/D, Fr0) point of the onset search."""
        return _onset_probe_spec(self.path, self.onset.name, self.base, h0_over_D, froude, self.allow_unsafe)


# --------------------------------------------------------------------------- reading


def load_study(path: str | Path) -> Study:
    """Read, expand and validate a study file; raise :class:`StudyError` naming what is wrong."""
    path = Path(path)
    data = _read_toml(path)
    _reject_unknown(path, "the file", data, _TOP_TABLES)
    head = _study_table(path, data.get("study", {}))
    name = head.get("name", path.stem)
    if not _NAME_RE.match(name):
        raise StudyError(f"{path}: the study name {name!r} (from [study] name or the file name) is not allowed: "
                         f"expected {_STUDY_KEYS['name']}")
    overrides = _section_overrides(path, data)
    base = _apply(path, "study-wide tables", _load_scene(path, _scene_path(path, head["scene"], "[study] scene")),
                  overrides)
    unsafe = tuple(head.get("allow_unsafe", ()))
    runs, axes = _expand_runs(path, data, base, overrides, unsafe)
    onset = _onset_settings(path, data["onset"]) if "onset" in data else None
    if onset is not None:
        _check_onset_scene(path, base, onset, unsafe)
        _add_axis(axes, "scene.h0_over_D")
        _add_axis(axes, "scene.froude")
    if not runs and onset is None:
        raise StudyError(f"{path}: the study has no runs: add a [grid], a [[case]] or an [onset] table")
    _reject_duplicates(path, runs)
    _reject_unsupported_scenes(path, runs)
    return Study(name=name, path=path, title=head.get("title", name), description=head.get("description", ""),
                 base=base, runs=tuple(runs), axes=tuple(axes), onset=onset, allow_unsafe=unsafe,
                 retries=head.get("retries", 2))


def _expand_runs(path: Path, data: Mapping, base: RunConfig, overrides: Mapping, unsafe) -> tuple[list, list]:
    """Grids and cases, in the order the file names them, as runs; and the parameters they set."""
    runs: list[RunSpec] = []
    axes: list[str] = []
    for table in (k for k in data if k in ("grid", "case")):
        if table == "grid":
            for grid_name, grid in _grids(path, data["grid"]):
                for key in grid["axes"]:
                    _add_axis(axes, key)
                runs.extend(_expand_grid(path, base, grid_name, grid, unsafe))
            continue
        for case in _cases(path, data["case"]):
            for key in case["values"]:
                _add_axis(axes, key)
            case_base = base
            if "scene_file" in case:
                case_file = _scene_path(path, case["scene_file"], f"[[case]] {case['name']!r} scene_file")
                case_base = _apply(path, "study-wide tables", _load_scene(path, case_file), overrides)
            runs.append(_make_spec(path, case["name"], case_base, case["values"], unsafe + case["allow_unsafe"]))
    return runs, axes


def select_runs(runs, patterns: list[str] | None) -> list:
    """Runs whose label matches any of the glob patterns (all runs when there are none)."""
    if not patterns:
        return list(runs)
    return [r for r in runs if any(fnmatch.fnmatchcase(r.label, p) for p in patterns)]


# --------------------------------------------------------------------------- tables


def _read_toml(path: Path) -> dict:
    if path.is_dir():
        found = sorted(p.name for p in path.glob("*.toml"))[:8]
        hint = f"; it holds {', '.join(found)}" if found else ""
        raise StudyError(f"study file {path} is a folder, not a study file: give a .toml file{hint}")
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise StudyError(f"study file {path} does not exist") from None
    except tomllib.TOMLDecodeError as err:
        raise StudyError(f"{path}: not valid TOML: {err}") from None
    except UnicodeDecodeError as err:
        raise StudyError(f"{path}: not a text file (TOML is UTF-8 text): {err.reason} at byte {err.start}") from None
    except OSError as err:
        raise StudyError(f"study file {path} cannot be read: {err.strerror or err}") from None


def _reject_unknown(path: Path, where: str, table: Mapping, known) -> None:
    unknown = [k for k in table if k not in known]
    if unknown:
        raise StudyError(f"{path}: {where}: unknown key {unknown[0]!r}; known keys: {', '.join(known)}")


def _study_table(path: Path, table) -> dict:
    if not isinstance(table, Mapping):
        raise StudyError(f"{path}: [study] must be a table")
    _reject_unknown(path, "[study]", table, _STUDY_KEYS)
    if "scene" not in table:
        raise StudyError(f"{path}: [study] scene is missing: the base scene file, e.g. "
                         f"scene = \"scenes/calibration_helical.toml\"")
    for key in ("name", "title", "description", "scene"):
        if key in table and not isinstance(table[key], str):
            raise StudyError(f"{path}: [study] {key} = {table[key]!r} has the wrong type: expected {_STUDY_KEYS[key]}")
    _allow_unsafe(path, "[study]", table)
    check_range(f"{path}: [study] retries", table.get("retries", 2), lambda v: v >= 0, _STUDY_KEYS["retries"],
                integer=True, error=StudyError)
    return dict(table)


def _allow_unsafe(path: Path, where: str, table: Mapping) -> tuple[str, ...]:
    value = table.get("allow_unsafe", [])
    if not isinstance(value, list) or not all(isinstance(v, str) and "." in v for v in value):
        raise StudyError(f"{path}: {where} allow_unsafe = {value!r} has the wrong type: "
                         f"expected a list of SECTION.KEY names, e.g. [\"fluid.sound_speed\"]")
    return tuple(value)


def _scene_path(path: Path, value, where: str) -> Path:
    if not isinstance(value, str):
        raise StudyError(f"{path}: {where} = {value!r} has the wrong type: expected a path string")
    scene = (path.parent / value)
    if not scene.is_file():
        raise StudyError(f"{path}: {where} = {value!r}: no such scene file ({scene})")
    return scene


def _load_scene(path: Path, scene: Path) -> RunConfig:
    """The scene file as a configuration; validation waits until every change is applied."""
    try:
        return load_scene_file(scene, check=False)
    except ConfigError as err:
        raise StudyError(f"{path}: {err}") from None


def _section_overrides(path: Path, data: Mapping) -> dict[str, Any]:
    flat = {}
    for section in PARAMETER_SECTIONS:
        table = data.get(section, {})
        if not isinstance(table, Mapping):
            raise StudyError(f"{path}: [{section}] must be a table of study-wide changes")
        flat.update(flatten(table, section))
    if "scene.name" in flat:
        raise StudyError(f"{path}: [scene] name: the scene is chosen by the scene file in [study] scene; "
                         f"it cannot be changed here")
    return flat


def _parameter_values(path: Path, where: str, table: Mapping, reserved) -> dict[str, Any]:
    """The SECTION.KEY entries of a grid or case table, checked for their section."""
    values = flatten({k: v for k, v in table.items() if k not in reserved}, "")
    for key in values:
        section = key.partition(".")[0]
        if section not in PARAMETER_SECTIONS or "." not in key:
            raise StudyError(f"{path}: {where}: unknown key {key!r}; expected {', '.join(sorted(reserved))} or "
                             f"SECTION.KEY with SECTION one of {', '.join(PARAMETER_SECTIONS)}")
        if key == "scene.name":
            raise StudyError(f"{path}: {where}: scene.name cannot be swept; use scene_file in a [[case]]")
    return values


def _as_list(path: Path, kind: str, value) -> list:
    if value is None:
        return []
    if isinstance(value, Mapping):
        return [value]
    if isinstance(value, list) and all(isinstance(v, Mapping) for v in value):
        return value
    raise StudyError(f"{path}: [{kind}] must be a table or an array of tables ([[{kind}]])")


def _grids(path: Path, value):
    tables = _as_list(path, "grid", value)
    for i, table in enumerate(tables, start=1):
        default = "grid" if len(tables) == 1 else f"grid{i}"
        name = table.get("name", default)
        where = f"[grid {name!r}]"
        if not isinstance(name, str) or not name:
            raise StudyError(f"{path}: [grid] number {i}: name = {name!r} has the wrong type: expected a string")
        axes = _parameter_values(path, where, table, ("name", "allow_unsafe"))
        if not axes:
            raise StudyError(f"{path}: {where} has no axes: give SECTION.KEY = [values, ...]")
        for key, values in axes.items():
            if not isinstance(values, list):
                raise StudyError(f"{path}: {where} {key} = {values!r} has the wrong type: expected a list of values")
            if not values:
                raise StudyError(f"{path}: {where} {key} is an empty axis: give at least one value")
            for i, v in enumerate(values):
                _check_scalar(path, f"{where} {key}", v)
                if any(v == w and isinstance(v, bool) == isinstance(w, bool) for w in values[:i]):
                    raise StudyError(f"{path}: {where} {key} = {values!r} lists {v!r} twice: a grid runs every "
                                     f"combination of its axes' values, so give each value once")
        yield name, {"axes": axes, "allow_unsafe": _allow_unsafe(path, where, table)}


def _cases(path: Path, value):
    for i, table in enumerate(_as_list(path, "case", value), start=1):
        name = table.get("name")
        if not isinstance(name, str) or not name:
            raise StudyError(f"{path}: [[case]] number {i}: name = {name!r} is missing or has the wrong type: "
                             f"expected a string")
        where = f"[[case]] {name!r}"
        values = _parameter_values(path, where, table, ("name", "scene_file", "allow_unsafe"))
        for key, v in values.items():
            _check_scalar(path, f"{where} {key}", v)
        case = {"name": name, "values": values, "allow_unsafe": _allow_unsafe(path, where, table)}
        if "scene_file" in table:
            case["scene_file"] = table["scene_file"]
        yield case


def _check_scalar(path: Path, where: str, value) -> None:
    if isinstance(value, (list, Mapping)):
        raise StudyError(f"{path}: {where}: value {value!r} has the wrong type: expected a number, string or boolean")


_ONSET_KEYS = {
    "name": (str, "a string"),
    "h0_over_D": (list, "a non-empty list of numbers in (0, 1)"),
    "tolerance": (float, "a number > 0"),
    "max_runs": (int, "an integer >= 2"),
    "bracket_half_width": (float, "a number > 0"),
    "widen_factor": (float, "a number >= 1"),
    "froude_min": (float, "a number > 0"),
    "froude_max": (float, "a number > froude_min"),
}


def _onset_settings(path: Path, table) -> OnsetSettings:
    if not isinstance(table, Mapping):
        raise StudyError(f"{path}: [onset] must be a table")
    _reject_unknown(path, "[onset]", table, _ONSET_KEYS)
    kwargs = {}
    for key, value in table.items():
        kind, allowed = _ONSET_KEYS[key]
        wrong = not (is_number(value, integer=kind is int) if kind in (int, float) else isinstance(value, kind))
        if wrong:
            raise StudyError(f"{path}: [onset] {key} = {value!r} has the wrong type: expected {allowed}")
        kwargs[key] = float(value) if kind is float else value
    etas = kwargs.get("h0_over_D", [])
    if not etas:
        raise StudyError(f"{path}: [onset] h0_over_D is an empty axis: expected {_ONSET_KEYS['h0_over_D'][1]}")
    for k, eta in enumerate(etas):
        check_range(f"{path}: [onset] h0_over_D[{k}]", eta, lambda v: 0 < v < 1, "(0, 1)", error=StudyError)
    kwargs["h0_over_D"] = tuple(float(e) for e in etas)
    settings = OnsetSettings(**kwargs)
    checks = (
        ("tolerance", lambda v: v > 0),
        ("max_runs", lambda v: v >= 2),
        ("bracket_half_width", lambda v: v > 0),
        ("widen_factor", lambda v: v >= 1),
        ("froude_min", lambda v: v > 0),
        ("froude_max", lambda v: v > settings.froude_min),
    )
    for key, ok in checks:
        check_range(f"{path}: [onset] {key}", getattr(settings, key), ok, _ONSET_KEYS[key][1],
                    integer=_ONSET_KEYS[key][0] is int, error=StudyError)
    return settings


# --------------------------------------------------------------------------- runs


def _apply(path: Path, where: str, config: RunConfig, overrides: Mapping[str, Any]) -> RunConfig:
    try:
        return with_overrides(config, overrides)
    except ConfigError as err:
        raise StudyError(f"{path}: {where}: {err}") from None


def _format_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return format(value, ".6g")
    return str(value)


def _label_part(values: Mapping[str, Any]) -> str:
    leaves = [k.rpartition(".")[2] for k in values]
    names = [leaf if leaves.count(leaf) == 1 else key for leaf, key in zip(leaves, values)]
    return ",".join(f"{n}={_format_value(v)}" for n, v in zip(names, values.values()))


def _make_spec(path: Path, label: str, base: RunConfig, values: Mapping[str, Any], unsafe,
               config: RunConfig | None = None) -> RunSpec:
    """The run ``values`` make of ``base``, validated; ``config`` when the caller built it already."""
    if config is None:
        config = _apply(path, f"case {label!r}", base, values)
    try:
        validate(config, allow_unsafe=unsafe)
    except ConfigError as err:
        raise StudyError(f"{path}: case {label!r}: {err}") from None
    return RunSpec(label=label, config=config, run_id=run_id(config), params=dict(values),
                   allow_unsafe=tuple(dict.fromkeys(unsafe)))


def _expand_grid(path: Path, base: RunConfig, name: str, grid: Mapping, unsafe) -> list[RunSpec]:
    keys = list(grid["axes"])
    specs = []
    labels: dict[str, dict] = {}
    for combo in itertools.product(*(grid["axes"][k] for k in keys)):
        values = dict(zip(keys, combo))
        label = f"{name}/{_label_part(values)}"
        if label in labels:
            raise StudyError(f"{path}: [grid {name!r}] values {labels[label]} and {values} are both labelled "
                             f"{label!r}: labels print values to 6 significant digits, so give grid values that "
                             f"differ within 6 digits")
        labels[label] = values
        specs.append(_make_spec(path, label, base, values, unsafe + grid["allow_unsafe"]))
    return specs


def _add_axis(axes: list[str], key: str) -> None:
    if key not in axes:
        axes.append(key)


def _reject_duplicates(path: Path, runs: list[RunSpec]) -> None:
    by_label: dict[str, RunSpec] = {}
    by_id: dict[str, RunSpec] = {}
    for spec in runs:
        if spec.label in by_label:
            raise StudyError(f"{path}: two runs are labelled {spec.label!r}: give every case its own name")
        if spec.run_id in by_id:
            first = by_id[spec.run_id]
            raise StudyError(f"{path}: duplicate runs: cases {first.label!r} and {spec.label!r} resolve to the same "
                             f"parameters (run_id {spec.run_id}); remove one of them")
        by_label[spec.label] = by_id[spec.run_id] = spec


def _reject_unsupported_scenes(path: Path, runs: list[RunSpec]) -> None:
    """Every run needs a scene with a run file, and all of one kind: a study file (study.nc)
    holds one kind's results, and conduit runs and inflow tests share none."""
    from ..run.kinds import run_kind_of

    first_of_kind = {}
    for run in runs:
        try:
            kind = run_kind_of(run.config)
        except ConfigError as err:
            raise StudyError(f"{path}: case {run.label!r}: {err}") from None
        first_of_kind.setdefault(kind, run)
    if len(first_of_kind) > 1:
        (kind, run), (other_kind, other) = list(first_of_kind.items())[:2]
        raise StudyError(f"{path}: case {run.label!r} is {kind.title} and case {other.label!r} "
                         f"{other_kind.title}: put them in separate studies")


_ONSET_SCENE_FIELDS = ("h0_over_D", "froude", "diameter", "bend_radius", "deflection_deg")


def _check_onset_scene(path: Path, base: RunConfig, onset: OnsetSettings, unsafe) -> None:
    """The search needs a pipe-bend scene; its first brackets are validated before any compute.

    Later probes (a widened bracket) are validated when the search reaches them; one that is
    not a valid run (say, too fast for the speed of sound) ends that h0/D's search with the
    reason.
    """
    missing = [f for f in _ONSET_SCENE_FIELDS if not hasattr(base.scene, f)]
    if missing:
        raise StudyError(f"{path}: [onset] needs a pipe-bend scene with fields {', '.join(_ONSET_SCENE_FIELDS)}; "
                         f"scene {base.scene.name!r} lacks {', '.join(missing)}")
    for search, _ in searches_for(onset, base.scene):
        for froude in (search.lo, search.hi):
            _onset_probe_spec(path, onset.name, base, search.h0_over_D, froude, unsafe)


def _onset_probe_spec(path: Path, name: str, base: RunConfig, h0_over_D: float, froude: float, unsafe) -> RunSpec:
    """One probe of the onset search.

    A probe whose flow is slower than the study's t_end allows for (low Fr0: the inflow takes
    longer to cross the domain) runs longer: its t_end is raised to the shortest in which it can
    become steady (sphflow.scenes.conduit.run_time_needed), rounded up to 0.1 s, so that the
    search is not left with probes that cannot establish their class.
    """
    values = {"scene.h0_over_D": h0_over_D, "scene.froude": froude}
    label = f"{name}/{_label_part(values)}"
    probe = _apply(path, f"case {label!r}", base, values)
    try:
        needed = run_time_needed(probe.scene, probe)[0]
    except (ConfigError, ValueError, TypeError, AttributeError, ZeroDivisionError):
        needed = 0.0  # a probe the scene checks refuse: _make_spec names why
    if needed <= base.time.t_end:
        return _make_spec(path, label, base, values, unsafe, config=probe)
    values["time.t_end"] = math.ceil(needed * 10.0) / 10.0
    return _make_spec(path, label, base, values, unsafe)


__all__ = ["StudyError", "RunSpec", "OnsetSettings", "Study", "load_study", "select_runs",
           "PARAMETER_SECTIONS"]
