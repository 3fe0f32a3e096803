"""The data files that ship inside the package, and where to find them.

- ``curves/``: the experimental and screening limit curves the onset map draws
  (sphflow.report.limit_curves reads them; each file names its source);
- ``reference/``: the reference data the checks compare with (sphflow.checks.dam_break: the
  Koshizuka & Oka measurement and the DualSPHysics 5.0 peer run; each CSV's header says where
  it comes from).

They are found with importlib.resources, so they are where the installed package is, whether it
was installed from a checkout in editable mode or as a wheel; the user's own files (studies/,
pipelines/, results/) are found from the current folder instead (sphflow.project).
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def package_folder() -> Path:
    """The folder of the installed sphflow package, its Python source included (the checkout's
    sphflow/ in an editable install, site-packages/sphflow otherwise)."""
    # pip installs sphflow as plain files (a wheel is unpacked into site-packages, an editable
    # install points at the checkout), never as a zip, so files() names a real folder and the
    # readers (glob, pandas, git) can take it as a Path.
    return Path(str(files("sphflow")))


def _shipped(*parts: str) -> Path:
    return package_folder() / "data" / Path(*parts)


def curve_folder() -> Path:
    """The folder of the shipped limit-curve files (``*.toml``)."""
    return _shipped("curves")


def reference_file(name: str) -> Path:
    """A shipped reference data file by name, e.g. ``dam_break_koshizuka_oka_1996.csv``."""
    path = _shipped("reference", name)
    if not path.is_file():
        raise FileNotFoundError(f"reference data {name!r} is not shipped with sphflow ({path.parent})")
    return path


__all__ = ["package_folder", "curve_folder", "reference_file"]
