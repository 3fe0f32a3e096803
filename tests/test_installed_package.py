"""sphflow installed as a wheel (``pip install .``, not editable) works from any folder.

An editable install leaves the package in its checkout, so code that finds files beside its
own source (``Path(__file__).parent.parent / "studies"``) passes every other test and breaks
for a user who installed a wheel. Here the package is installed into a fresh virtual
environment (no system site-packages; its dependencies are this environment's, appended by a
.pth file so that nothing but sphflow is installed) and run from folders that are not the
checkout: the shipped limit curves must reach the report (sphflow.data), and a pipeline must be
found in the project folder it is run from (sphflow.project).
"""

from __future__ import annotations

import os
import shutil
import site
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def run(command, cwd, **kwargs):
    """``command`` in ``cwd`` with no PYTHONPATH, so that only the installed sphflow can be imported."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run([str(c) for c in command], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=300, **kwargs)


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(the venv's sphflow command, its python) after ``pip install --no-deps`` of a copy of the
    checkout's package files (a copy, so that the build leaves nothing in the checkout)."""
    root = tmp_path_factory.mktemp("installed")
    source = root / "source"
    source.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO / name, source / name)
    shutil.copytree(REPO / "sphflow", source / "sphflow", ignore=shutil.ignore_patterns("__pycache__"))
    venv = root / "venv"
    done = run([sys.executable, "-m", "venv", "--without-pip", venv], root)
    assert done.returncode == 0, done.stderr
    python = venv / "bin" / "python"
    purelib = run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], root).stdout.strip()
    Path(purelib, "dependencies.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    done = run([sys.executable, "-m", "pip", "--python", python, "install", "--quiet", "--no-deps", source], root)
    assert done.returncode == 0, done.stdout + done.stderr
    where = run([python, "-c", "import sphflow; print(sphflow.__file__)"], root)
    assert Path(where.stdout.strip()).is_relative_to(purelib), where  # the wheel's copy, not the checkout
    return venv / "bin" / "sphflow", python


def test_the_report_finds_the_shipped_limit_curves(installed, tmp_path):
    sphflow, _ = installed
    results = tmp_path / "results"
    shutil.copytree(REPO / "results" / "sensitivity_alpha", results / "sensitivity_alpha",
                    ignore=shutil.ignore_patterns("report"))
    done = run([sphflow, "report", results / "sensitivity_alpha", "--out", tmp_path / "report"], tmp_path)
    assert done.returncode == 0, done.stderr
    assert "Limit-curve folder" not in done.stderr  # the warning of a curve folder that is not there
    page = (tmp_path / "report" / "report.html").read_text(encoding="utf-8")
    for curve in ("kolarevic_2015.toml", "screening_knapp_ippen.toml", "hager_gisonni.toml"):
        assert curve in page


def test_the_checks_read_their_shipped_reference_data(installed, tmp_path):
    _, python = installed
    done = run([python, "-c", "from sphflow.checks.dam_break import dualsphysics_front, koshizuka_oka_front\n"
                              "print(len(koshizuka_oka_front()), sorted(dualsphysics_front()))"], tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split(maxsplit=1)[1].strip() == "[20, 40, 80]"
    assert run([installed[0], "check", "hydrostatic", "--help"], tmp_path).returncode == 0


def test_a_pipeline_is_found_in_the_project_folder_it_is_run_from(installed, tmp_path):
    sphflow, _ = installed
    project = tmp_path / "project"
    for folder in ("pipelines", "studies"):
        shutil.copytree(REPO / folder, project / folder, ignore=shutil.ignore_patterns("__pycache__"))
    dry_run = ["pipeline", "quick", "--dry-run", "--executor", "serial"]
    done = run([sphflow, *dry_run], project)
    assert done.returncode == 0, done.stderr
    assert "would then build the report" in done.stdout
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    assert run([sphflow, *dry_run, "--root", project], elsewhere).returncode == 0
    done = run([sphflow, *dry_run], elsewhere)  # no pipelines/ here: refused, naming where it looked
    assert done.returncode == 2 and str(elsewhere / "pipelines" / "quick.toml") in done.stderr
