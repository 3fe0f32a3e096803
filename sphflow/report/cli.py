"""The ``report`` subcommand: ``sphflow report RESULTS_DIR [--out DIR] [--curves DIR] [--root DIR]``.

The lead wires it into ``sphflow/cli.py`` with ``add_subcommand(subparsers)``; the handler
returns an exit code (0 ok, 2 when the results folder is missing, empty or unreadable, --out
cannot be written, or a limit-curve folder given with --curves does not exist). Every warning of
the page (an unreadable run file, a rebuilt study.nc, ...) is printed on stderr too.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from pathlib import Path

from ..project import add_root_option


def report_command(results_dir, out_dir=None, curves=None, root=None) -> int:
    """``sphflow report``: build the report of ``results_dir`` (into ``out_dir``, default
    RESULTS_DIR/report; limit curves from ``curves``, default the shipped ones; the project's
    study files from ``root``/studies, default the current folder's), print where it went and
    its warnings; returns the exit code. ``sphflow pipeline`` ends with it."""
    from ..outdir import check_out_dir
    from . import build
    from .collect import ResultsError

    if curves is not None and not Path(curves).is_dir():
        print(f"sphflow report: error: {curves}: limit-curve folder does not exist", file=sys.stderr)
        return 2
    out = out_dir if out_dir is not None else Path(results_dir) / "report"
    try:
        check_out_dir(out, create=False)  # a file, under a file, no permission: before anything is read
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", build.ReportWarning)
            page = build.build_report(results_dir, out_dir, curves, root)
    except (ResultsError, ValueError) as err:
        print(f"sphflow report: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:  # the output folder could not be made or written after all
        print(f"sphflow report: error: --out {out} cannot be written: {err.strerror or err} "
              f"({type(err).__name__})", file=sys.stderr)
        return 2
    for w in caught:  # the page shows them too; a terminal user should not have to open it
        if issubclass(w.category, build.ReportWarning):
            print(f"sphflow report: warning: {w.message}", file=sys.stderr)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    print(f"wrote {page}")
    print(f"figures in {page.parent / 'figures'}, tables in {page.parent / 'tables'}")
    return 0


def _report(args) -> int:
    return report_command(args.results_dir, args.out, args.curves, args.root)


def add_subcommand(subparsers) -> argparse.ArgumentParser:
    """Register ``report`` on an ``argparse`` subparsers object; returns the new parser."""
    parser = subparsers.add_parser(
        "report", help="regenerate figures, tables and report.html from a results folder (netCDF only)",
        description="Regenerate every figure (PNG + SVG), table (CSV, Markdown, LaTeX) and a self-contained "
                    "report.html from results/<study>/ (study.nc + runs/*.nc) or a folder of such studies. "
                    "Never runs a simulation.")
    parser.add_argument("results_dir", metavar="RESULTS_DIR", help="a study folder or a parent of study folders")
    parser.add_argument("--out", default=None, help="output folder (default: RESULTS_DIR/report)")
    parser.add_argument("--curves", default=None,
                        help="limit-curve folder (default: the curves shipped with sphflow, sphflow/data/curves)")
    add_root_option(parser)
    parser.set_defaults(func=_report)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry point (``python -m sphflow.report.cli RESULTS_DIR``)."""
    parser = argparse.ArgumentParser(prog="sphflow")
    add_subcommand(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["report", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
