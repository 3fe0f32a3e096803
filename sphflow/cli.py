"""``sphflow`` command line: ``run`` (one scene file), ``check`` (verification scenes) and
``bench`` (speed and memory); ``sweep`` and ``report`` when the study and report packages load.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .project import add_root_option
from .study.cli import add_checkpoint_option, add_execution_options, check_checkpoint_every
from .study.cli import add_subcommand as add_sweep_subcommand


def _check_dam_break(args, out: Path) -> None:
    from .checks import dam_break

    dam_break.check(out, args.divisions, args.alpha)


def _check_hydrostatic(args, out: Path) -> None:
    from .checks import hydrostatic

    hydrostatic.check(out, args.dims)


def _check_inflow_2d(args, out: Path) -> None:
    from .checks import inflow_2d

    inflow_2d.check(out, args.dp)


#: ``sphflow check NAME``: each check's options handed to its module's ``check`` (sphflow.checks),
#: which refuses what does not fit this machine's memory before building anything.
CHECKS = {"dam_break": _check_dam_break, "hydrostatic": _check_hydrostatic, "inflow_2d": _check_inflow_2d}


def _check(args) -> int:
    for divisions in args.divisions:
        if divisions < 4:
            raise ValueError(f"--divisions = {divisions} is out of range: allowed >= 4")
    if len(set(args.divisions)) != len(args.divisions):
        raise ValueError(f"--divisions = {' '.join(map(str, args.divisions))} repeats a spacing: give each once")
    CHECKS[args.case](args, Path(args.out) / args.case)
    return 0


def _run(args) -> int:
    from .config import run_id
    from .io.runfile import read_run_file
    from .run import run_kind_of
    from .scenefile import load_scene_file, parse_override

    check_checkpoint_every(args.checkpoint_every)
    overrides = dict(parse_override(text) for text in args.set or [])
    config = load_scene_file(args.scene_file, overrides)  # every error before any compute
    kind = run_kind_of(config)
    rid = run_id(config)
    out = Path(args.out)
    path = out / f"{rid}.nc"
    print(f"run {rid}: {config.scene.name} from {args.scene_file}, dp = {config.numerics.dp} m, "
          f"alpha = {config.numerics.alpha}, t_end <= {config.time.t_end} s")
    outcome = kind.run(config, path, out / f"{rid}.log", reference_profile=args.reference, progress=True,
                       checkpoint_every=args.checkpoint_every, resume=not args.fresh)
    ds = read_run_file(path)
    for line in kind.summary_lines(ds, outcome):
        print(line)
    print(f"wrote {path}")
    for warning in kind.warnings(ds, outcome, config):
        print(f"sphflow: warning: {warning}", file=sys.stderr)
    return EXIT_INCONCLUSIVE if outcome == "inconclusive" else 0


#: Exit status of ``sphflow run`` when the run could not establish its class.
EXIT_INCONCLUSIVE = 3


def _run_locked(args) -> int:
    """``sphflow run``: what can be refused without computing (scene file, --out, memory) and
    the run's lock (sphflow.study.lock: a run that another process is computing is refused),
    then :func:`_run` while the lock is held."""
    from .study.lock import RunLock, RunLockHeld

    path = _check_run_inputs(args)
    lock = RunLock(path, path.with_suffix(".log"))
    try:
        lock.acquire()
    except RunLockHeld as held:
        raise ValueError(f"run {path.stem} of {args.scene_file} is not started here: {held}; its log is "
                         f"{path.with_suffix('.log')}") from None
    try:
        return _run(args)
    finally:
        lock.release()


def _check_run_inputs(args) -> Path:
    """The scene file and --set read and checked, --out writable, and the run within this
    machine's memory (sphflow.memory); returns the run file's path. Nothing is built."""
    from .config import run_id
    from .memory import check_memory
    from .outdir import check_out_dir
    from .run import run_kind_of
    from .scenefile import load_scene_file, parse_override

    check_checkpoint_every(args.checkpoint_every)
    overrides = dict(parse_override(text) for text in args.set or [])
    config = load_scene_file(args.scene_file, overrides)
    run_kind_of(config)  # a scene with a run file
    check_memory(config, str(args.scene_file))
    out = check_out_dir(args.out)
    return out / f"{run_id(config)}.nc"


def _pipeline(args) -> int:
    from .pipeline import run_pipeline

    return run_pipeline(args.name, args)


def _bench(args) -> int:
    from .checks import bench

    bench.main(dp=args.dp, steps=args.steps, json_path=args.json, threads=args.threads,
               pair_loop=args.pair_loop, compare=args.compare, scaling=args.scaling,
               settle=args.settle, alternations=args.alternations, backend=args.backend,
               compare_backends=args.compare_backends, profile=args.profile, checkpoint=args.checkpoint)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sphflow", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run one scene file and write its netCDF run file")
    run.add_argument("scene_file", help="scene TOML file, e.g. studies/scenes/calibration_helical.toml")
    run.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                     help="override a parameter, e.g. --set numerics.dp=0.01 (repeatable)")
    run.add_argument("--out", default="results/runs", help="output folder (default: results/runs)")
    run.add_argument("--reference", help="reference profile CSV (theta_deg,z_m or s_m,z_m) for CV(RMSE)")
    add_checkpoint_option(run)
    run.add_argument("--fresh", action="store_true",
                     help="start from t = 0 even if a checkpoint of this run exists (it is deleted)")
    run.set_defaults(func=_run_locked)

    pipeline = sub.add_parser("pipeline", help="run a pipeline (pipelines/NAME.toml): its studies, then one report",
                              description="Sweep every study of pipelines/NAME.toml (each as sphflow sweep would, "
                                          "with the options below), then build one report. All study files are "
                                          "checked before the first run starts.")
    pipeline.add_argument("name", help="quick, workstation, paper (pipelines/NAME.toml of the project folder), "
                                       "or a pipeline TOML path")
    add_root_option(pipeline)
    add_execution_options(pipeline)
    pipeline.set_defaults(func=_pipeline)

    check = sub.add_parser("check", help="run a verification scene against its reference and write a picture")
    check.add_argument("case", choices=list(CHECKS))
    check.add_argument("--out", default="results/check", help="output folder (default: results/check)")
    check.add_argument("--divisions", type=int, nargs="+", default=[20], metavar="D",
                       help="dam break: dp = L / D (default 20); several, e.g. 10 20 40, also write a "
                            "convergence table and picture")
    check.add_argument("--alpha", type=float, default=0.1, help="dam break: artificial viscosity (default 0.1)")
    check.add_argument("--dims", type=int, default=2, choices=(2, 3), help="hydrostatic tank dimension")
    check.add_argument("--dp", type=float, default=0.0025, help="inflow_2d: particle spacing [m] (reference paper: 0.001)")
    check.set_defaults(func=_check)

    bench = sub.add_parser("bench", help="fixed 3D benchmark: particle-steps/s, pair interactions/s, bytes/particle")
    bench.add_argument("--dp", type=float, default=0.0125, help="particle spacing [m] (default 0.0125)")
    bench.add_argument("--steps", type=int, default=100, help="timed steps (default 100)")
    bench.add_argument("--json", help="also write the figures to this JSON file")
    bench.add_argument("--threads", type=int, help="numba threads (default: all cores)")
    bench.add_argument("--pair-loop", choices=("symmetric", "gather"), default="symmetric",
                       help="rate summation: symmetric (default, each pair once) or the reference gather loop")
    bench.add_argument("--compare", action="store_true",
                       help="measure both pair loops one after the other in this run")
    bench.add_argument("--settle", type=float, default=0.2, metavar="SECONDS",
                       help="simulated time run before timing, so that the flow is developed (default 0.2 s; "
                            "0 times the starting lattice, which flatters the figures)")
    bench.add_argument("--scaling", type=int, default=0, metavar="K",
                       help="also run K copies of the scene one after another (exactly K times the particles, "
                            "same neighbours), alternated with it, and print the cost ratios against the "
                            "linear target")
    bench.add_argument("--alternations", type=int, default=2, metavar="N",
                       help="timed blocks per case with --compare or --scaling, taken in turns (default 2)")
    bench.add_argument("--backend", choices=("cpu", "cuda"), default="cpu",
                       help="numerics.backend of the timed scene (default cpu; cuda needs pip install -e '.[cuda]' "
                            "and a GPU); with cuda the figures add the device name")
    bench.add_argument("--compare-backends", action="store_true",
                       help="time the CPU and the CUDA backend on the same scene, alternating timed blocks")
    bench.add_argument("--profile", action="store_true",
                       help="add the time of each phase of a step (sort, pair loop, integration, ...) per particle-step")
    bench.add_argument("--checkpoint", metavar="FILE",
                       help="time the simulation held by this run checkpoint (e.g. a developed pipe-bend flow) "
                            "instead of the bench scene")
    bench.set_defaults(func=_bench)
    add_sweep_subcommand(sub)
    try:
        from .report.cli import add_subcommand as add_report_subcommand
    except ImportError as err:  # the report layer (matplotlib) missing: the rest still works
        print(f"sphflow: note: sphflow.report.cli unavailable ({err})", file=sys.stderr)
    else:
        add_report_subcommand(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as err:  # ConfigError and argument range errors: clear message, no traceback
        print(f"sphflow: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as err:  # Ctrl-C or SIGTERM: what is complete (and checkpointed) is kept
        print(f"sphflow: interrupted{f': {err}' if str(err) else ''}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
