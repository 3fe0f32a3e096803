"""Pipelines: an ordered list of studies ending in one report (pipelines/NAME.toml).

    [pipeline]
    name = "quick"
    studies = ["studies/quick.toml"]      # relative to the project folder (the file's parent's parent)
    inflow_check_dp = 0.001               # optional: also run the reference paper's 2D inflow test

A pipeline named without ``.toml`` is ``pipelines/NAME.toml`` of the project folder (the
current folder, or ``--root``; sphflow.project). Each study is swept with the same code as
``sphflow sweep`` (finished runs are kept, so a pipeline resumes), then the 2D inflow check
when asked for, then one report over the results folder, each called as a function.
"""

from __future__ import annotations

import sys
import tomllib
from argparse import Namespace
from pathlib import Path

from .config import ConfigError
from .project import pipelines_folder

KNOWN_KEYS = {"name", "studies", "inflow_check_dp"}


def find_pipeline(name_or_path: str, root: str | Path | None = None) -> Path:
    """A pipeline file: ``name_or_path`` itself when it ends in .toml, else
    ``<root>/pipelines/<name>.toml`` (``root`` default: the current folder)."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        path = pipelines_folder(root) / f"{name_or_path}.toml"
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
    root = path.resolve().parent.parent  # the project folder: its studies/, and the report's
    resolved = [root / s for s in studies]
    for s in resolved:
        if not s.exists():
            raise ConfigError(f"{path}: pipeline.studies names {s}, which does not exist")
    dp = table.get("inflow_check_dp")
    if dp is not None and not (isinstance(dp, (int, float)) and dp > 0):
        raise ConfigError(f"{path}: pipeline.inflow_check_dp = {dp!r} is out of range: allowed > 0 m")
    return {"name": table.get("name", path.stem), "studies": resolved, "inflow_check_dp": dp, "root": root}


def run_pipeline(name_or_path: str, args) -> int:
    """Sweep every study of the pipeline with the execution options ``args``, then report.

    ``args`` carries the options of ``sphflow sweep`` (sphflow.study.cli.add_execution_options).
    Every study file is read and checked before the first run starts, so a bad file at the end
    of a day-long pipeline is reported at once. Ctrl-C stops the whole pipeline (exit 130);
    the same command resumes it. With ``--dry-run`` each study's plan is listed and nothing
    else happens.
    """
    from .report.cli import report_command
    from .study.cli import check_execution_options, run_sweep_command
    from .study.spec import load_study

    spec = load_pipeline(find_pipeline(name_or_path, args.root))
    check_execution_options(args)
    studies = [(path, load_study(path)) for path in spec["studies"]]
    out_dir = Path(args.out)
    worst = 0
    planned: dict = {}
    for path, study in studies:
        print(f"== pipeline {spec['name']}: sweep {path}", flush=True)
        code = run_sweep_command(Namespace(**vars(args), study=str(path), match=None), study=study, planned=planned)
        if code == 130:  # interrupted: the rest waits for the same command
            return code
        worst = max(worst, code)
    dp = spec["inflow_check_dp"]
    target = out_dir / studies[0][1].name if len(studies) == 1 else out_dir
    if args.dry_run:
        from .study.cost import cost_line, measured_speed

        print(f"== pipeline {spec['name']}: in all, each shared run counted once: "
              f"{cost_line(list(planned.values()), measured_speed(out_dir), out_dir)}")
        if any(study.onset is not None for _, study in studies):
            print(f"== pipeline {spec['name']}: plus the onset searches' probes, "
                  f"each about the cost of a run at its h0/D")
        if dp:
            print(f"== pipeline {spec['name']}: would then run the 2D inflow test at dp = {dp} m")
        print(f"== pipeline {spec['name']}: would then build the report over {target}")
        return worst
    if dp:
        print(f"== pipeline {spec['name']}: 2D inflow test at dp = {dp} m", flush=True)
        from .checks import inflow_2d

        try:
            inflow_2d.check(out_dir / "check" / "inflow_2d", dp)
        except ValueError as err:  # as ``sphflow check`` reports it; the report is built all the same
            print(f"sphflow: error: {err}", file=sys.stderr)
            worst = max(worst, 2)
    print(f"== pipeline {spec['name']}: report over {target}", flush=True)
    return max(worst, report_command(target, root=spec["root"]))
