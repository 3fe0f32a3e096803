"""The user's project folder: where studies/, pipelines/ and results/ are.

A project is the folder a user works in (a checkout of this repository is one): its study files
in ``studies/``, its pipelines in ``pipelines/``, its results in ``results/``. The package never
looks for them beside its own code (an installed sphflow sits in site-packages, away from any
project); they are found from the current folder, or from the folder given with ``--root``.
What ships with the package itself (limit curves, reference data) is in sphflow.data.
"""

from __future__ import annotations

from pathlib import Path


def project_root(root: str | Path | None = None) -> Path:
    """``root`` when given, else the current folder."""
    return Path(root) if root is not None else Path.cwd()


def studies_folder(root: str | Path | None = None) -> Path:
    """The project's study files (``<root>/studies``)."""
    return project_root(root) / "studies"


def pipelines_folder(root: str | Path | None = None) -> Path:
    """The project's pipeline files (``<root>/pipelines``)."""
    return project_root(root) / "pipelines"


def add_root_option(parser) -> None:
    """``--root DIR`` on an argparse parser (``args.root``, None: the current folder)."""
    parser.add_argument("--root", default=None, metavar="DIR",
                        help="the project folder holding studies/ and pipelines/ (default: the current folder)")


__all__ = ["project_root", "studies_folder", "pipelines_folder", "add_root_option"]
