"""Scene files: a TOML description of one run, turned into a validated :class:`RunConfig`.

A scene file has a ``[scene]`` table whose ``name`` picks the scene module (see
``sphflow.scenes.SCENES``) and whose other keys are that scene's fields, plus optional
``[fluid]``, ``[numerics]``, ``[time]`` and ``[output]`` tables. Every key is checked: an
unknown key, a wrong type or a value out of range is an error that names the file, the key
and the problem, raised before any particle is built.

    [scene]
    name = "pipe_bend"
    h0_over_D = 0.6
    froude = 2.28

    [numerics]
    dp = 0.0075
"""

from __future__ import annotations

import tomllib
from dataclasses import fields
from pathlib import Path
from typing import Any, Mapping

from .config import (SCHEMA_VERSION, ConfigError, FluidConfig, NumericsConfig, OutputConfig, RunConfig,
                     TimeConfig, dataclass_from_mapping, out_of_range, validate, with_overrides)

GROUPS = {"fluid": FluidConfig, "numerics": NumericsConfig, "time": TimeConfig, "output": OutputConfig}


def config_from_mapping(data: Mapping[str, Any], where: str = "scene file") -> RunConfig:
    """Build (but do not validate) a RunConfig from scene-file data.

    Also takes the ``parameters`` a run file saves (:func:`sphflow.config.to_dict`), whose
    ``schema_version`` must be this package's.
    """
    from .scenes import SCENES

    if "schema_version" in data and data["schema_version"] != SCHEMA_VERSION:
        raise out_of_range(f"{where}: schema_version", data["schema_version"], f"{SCHEMA_VERSION!r} (this sphflow)")
    unknown = set(data) - {"scene", "schema_version", *GROUPS}
    if unknown:
        raise ConfigError(f"{where}: unknown table(s) {', '.join(sorted(unknown))}; "
                          f"known: scene, {', '.join(GROUPS)}")
    scene_data = dict(data.get("scene", {}))
    name = scene_data.pop("name", None)
    if name not in SCENES:
        raise ConfigError(f"{where}: scene.name = {name!r} is not a known scene; known: {', '.join(sorted(SCENES))}")
    kwargs = {"scene": dataclass_from_mapping(SCENES[name], scene_data, f"{where}: scene")}
    for group, cls in GROUPS.items():
        table = data.get(group, {})
        if not isinstance(table, Mapping):
            raise ConfigError(f"{where}: [{group}] must be a table, got {table!r}")
        kwargs[group] = dataclass_from_mapping(cls, table, f"{where}: {group}")
    return RunConfig(**kwargs)


def load_scene_file(path: str | Path, overrides: Mapping[str, Any] | None = None,
                    check: bool = True) -> RunConfig:
    """Read a scene TOML file, apply ``{"section.key": value}`` overrides and validate.

    Errors name the file; validation errors are prefixed with it too.
    """
    path = Path(path)
    if path.is_dir():
        found = sorted(p.name for p in path.glob("*.toml"))[:8]
        hint = f"; it holds {', '.join(found)}" if found else ""
        raise ConfigError(f"scene file {path} is a folder, not a scene file: give a .toml file{hint}")
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"scene file {path} does not exist") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from None
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not a text file (TOML is UTF-8 text): {err.reason} at byte {err.start}") from None
    except OSError as err:
        raise ConfigError(f"scene file {path} cannot be read: {err.strerror or err}") from None
    config = config_from_mapping(data, str(path))
    if overrides:
        config = with_overrides(config, overrides)
    if check:
        try:
            validate(config)
        except ConfigError as err:
            raise ConfigError(f"{path}: {err}") from None
    return config


def parse_override(text: str) -> tuple[str, Any]:
    """``"numerics.alpha=0.1"`` -> ``("numerics.alpha", 0.1)``; the value is read as TOML."""
    key, sep, raw = text.partition("=")
    if not sep or "." not in key:
        raise ConfigError(f"--set {text!r}: expected SECTION.KEY=VALUE, e.g. numerics.dp=0.0075")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()  # a bare word is a string
    return key.strip(), value


def scene_field_names(name: str) -> list[str]:
    """Field names of a scene dataclass (for messages and study axes)."""
    from .scenes import SCENES

    return [f.name for f in fields(SCENES[name])]


__all__ = ["config_from_mapping", "load_scene_file", "parse_override", "scene_field_names"]
