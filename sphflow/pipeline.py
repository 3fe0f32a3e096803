"""Pipelines: an ordered list of studies ending in one report (pipelines/NAME.toml).

    [pipeline]
    name = "quick"
    studies = ["studies/quick.toml"]      # relative to the repository root (the file's parent's parent)
    inflow_check_dp = 0.001               # optional: also run the seed's 2D inflow test

Each study is swept with the same code as ``sphflow sweep`` (finished runs are kept, so a
pipeline resumes), then ``sphflow report`` builds one report over the results folder.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from .config import ConfigError

KNOWN_KEYS = {"name", "studies", "inflow_check_dp"}


def find_pipeline(name_or_path: str) -> Path:
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = Path(__file__).resolve().parent.parent / "pipelines" / f"{name_or_path}.toml"
    if not path.exists():
        raise ConfigError(f"pipeline {name_or_path!r}: {path} does not exist")
    return path


def load_pipeline(path: Path) -> dict:
    try:
        table = tomllib.loads(path.read_text()).get("pipeline")
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from None
    if not isinstance(table, dict):
        raise ConfigError(f"{path}: expected a [pipeline] table")
    unknown = set(table) - KNOWN_KEYS
    if unknown:
        raise ConfigError(f"{path}: unknown key(s) {', '.join(sorted(unknown))} in [pipeline]; known: "
                          f"{', '.join(sorted(KNOWN_KEYS))}")
    studies = table.get("studies")
    if not isinstance(studies, list) or not studies or not all(isinstance(s, str) for s in studies):
        raise ConfigError(f"{path}: pipeline.studies must be a non-empty list of study file paths")
    root = path.resolve().parent.parent
    resolved = [root / s for s in studies]
    for s in resolved:
        if not s.exists():
            raise ConfigError(f"{path}: pipeline.studies names {s}, which does not exist")
    dp = table.get("inflow_check_dp")
    if dp is not None and not (isinstance(dp, (int, float)) and dp > 0):
        raise ConfigError(f"{path}: pipeline.inflow_check_dp = {dp!r} is out of range: allowed > 0 m")
    return {"name": table.get("name", path.stem), "studies": resolved, "inflow_check_dp": dp}


def run_pipeline(name_or_path: str, out: str = "results", extra_sweep_args: list[str] | None = None) -> int:
    from .cli import main

    spec = load_pipeline(find_pipeline(name_or_path))
    out_dir = Path(out)
    worst = 0
    for study in spec["studies"]:
        print(f"== pipeline {spec['name']}: sweep {study}", flush=True)
        code = main(["sweep", str(study), "--out", str(out_dir), *(extra_sweep_args or [])])
        if code == 2:  # a bad study file: nothing was computed, stop here
            return code
        worst = max(worst, code)
    if spec["inflow_check_dp"]:
        print(f"== pipeline {spec['name']}: 2D inflow test at dp = {spec['inflow_check_dp']} m", flush=True)
        main(["check", "inflow_2d", "--dp", str(spec["inflow_check_dp"]), "--out", str(out_dir / "check")])
    target = out_dir / Path(spec["studies"][0]).stem if len(spec["studies"]) == 1 else out_dir
    print(f"== pipeline {spec['name']}: report over {target}", flush=True)
    code = main(["report", str(target)])
    return max(worst, code)
