"""``sphflow`` command line: ``check`` (verification scenes) and ``bench`` (speed and memory).

``run``, ``sweep``, ``report`` and ``pipeline`` arrive with the pipe-bend scene and the study
runner; until then they are not offered.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

CHECKS = ("dam_break", "hydrostatic")


def _check(args) -> int:
    from . import verification

    if args.divisions < 4:
        raise ValueError(f"--divisions = {args.divisions} is out of range: allowed >= 4")
    out = Path(args.out) / args.case
    if args.case == "dam_break":
        result = verification.run_dam_break(divisions=args.divisions, alpha=args.alpha)
        paths = verification.write_dam_break_report(result, out)
        print(f"2D dam break (Koshizuka & Oka 1996), dp = L/{args.divisions}, alpha = {args.alpha}: "
              f"{result.particles} particles, {result.steps} steps, {result.wall_seconds:.1f} s")
        print(result.comparison.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
        print(f"max |error| for T <= 2: {result.max_relative_error(2.0):.1%}; for T <= 3: {result.max_relative_error(3.0):.1%}")
    else:
        result = verification.run_hydrostatic_tank(dims=args.dims)
        paths = verification.write_hydrostatic_report(result, out)
        print(f"hydrostatic tank {args.dims}D: mean relative pressure error in the lower half "
              f"{result.mean_relative_error:.2%}; fluid particles {result.fluid_before} -> {result.fluid_after}; "
              f"crossed walls {result.crossed_walls}")
    for p in paths:
        print(f"wrote {p}")
    return 0


def _bench(args) -> int:
    from . import bench

    bench.main(dp=args.dp, steps=args.steps, json_path=args.json, threads=args.threads)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="sphflow", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    check = sub.add_parser("check", help="run a verification scene against its reference and write a picture")
    check.add_argument("case", choices=CHECKS)
    check.add_argument("--out", default="results/check", help="output folder (default: results/check)")
    check.add_argument("--divisions", type=int, default=20, help="dam break: dp = L / DIVISIONS (default 20)")
    check.add_argument("--alpha", type=float, default=0.1, help="dam break: artificial viscosity (default 0.1)")
    check.add_argument("--dims", type=int, default=2, choices=(2, 3), help="hydrostatic tank dimension")
    check.set_defaults(func=_check)

    bench = sub.add_parser("bench", help="fixed 3D benchmark: particle-steps/s, pair interactions/s, bytes/particle")
    bench.add_argument("--dp", type=float, default=0.0125, help="particle spacing [m] (default 0.0125)")
    bench.add_argument("--steps", type=int, default=100, help="timed steps (default 100)")
    bench.add_argument("--json", help="also write the figures to this JSON file")
    bench.add_argument("--threads", type=int, help="numba threads (default: all cores)")
    bench.set_defaults(func=_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as err:  # ConfigError and argument range errors: clear message, no traceback
        print(f"sphflow: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
