"""numba's cache folder per version of the source (sphflow.kernel_cache).

The failure it prevents, shown first with numba's own cache folders (the negative control): a
cached kernel that inlines a function of another module keeps the old code after that module
alone changed. Then: the same edit with the versioned folder runs the new code; importing
sphflow points numba at the package's digest, leaves a user's NUMBA_CACHE_DIR alone, works when
numba was imported first; old versions are removed beyond KEEP.
"""

import os
import subprocess
import sys
import time
from pathlib import Path

from sphflow.kernel_cache import KEEP, MARK, folder_digest, use_versioned_cache

PACKAGE = Path(__file__).resolve().parents[1] / "sphflow"

INNER = """
from numba import njit

@njit(cache=True, inline="always")
def value():
    return {value}
"""
OUTER = """
from numba import njit
from inner import value

@njit(cache=True)
def call():
    return value()
"""
RUN = """
import sys
sys.path.insert(0, {kernels!r})
if {versioned}:
    from sphflow.kernel_cache import use_versioned_cache
    use_versioned_cache({kernels!r}, {root!r})  # after sphflow's own, which it replaces
import outer
print(outer.call())
"""


def clean_env(**extra):
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", MARK)}
    env.update(extra)
    return env


def python(code, **extra_env) -> str:
    done = subprocess.run([sys.executable, "-c", code], env=clean_env(**extra_env), capture_output=True, text=True,
                          check=True)
    return done.stdout.strip()


def edited_twice(tmp_path, versioned: bool) -> tuple[str, str]:
    kernels = tmp_path / "kernels"
    kernels.mkdir()
    (kernels / "outer.py").write_text(OUTER)
    code = RUN.format(kernels=str(kernels), versioned=versioned, root=str(tmp_path / "cache"))
    (kernels / "inner.py").write_text(INNER.format(value=1))
    first = python(code)
    time.sleep(0.05)
    (kernels / "inner.py").write_text(INNER.format(value=2))
    return first, python(code)


def test_numbas_own_cache_keeps_an_inlined_functions_old_code(tmp_path):
    assert edited_twice(tmp_path, versioned=False) == ("1", "1")


def test_the_versioned_folder_runs_the_edited_code(tmp_path):
    assert edited_twice(tmp_path, versioned=True) == ("1", "2")


def test_importing_sphflow_points_numba_at_the_packages_digest(tmp_path):
    expected = str(tmp_path / "sphflow" / "numba" / folder_digest(PACKAGE))
    show = "import os, sphflow, numba; print(numba.config.CACHE_DIR, os.environ['NUMBA_CACHE_DIR'])"
    assert python(show, XDG_CACHE_HOME=str(tmp_path)).split() == [expected, expected]
    numba_first = "import numba, sphflow; print(numba.config.CACHE_DIR)"
    assert python(numba_first, XDG_CACHE_HOME=str(tmp_path)) == expected
    mine = str(tmp_path / "mine")
    assert python(show, XDG_CACHE_HOME=str(tmp_path), NUMBA_CACHE_DIR=mine).split() == [mine, mine]
    # inherited from a sphflow process of another version: this one takes its own folder
    other = str(tmp_path / "sphflow" / "numba" / "another-version")
    inherited = python(show, XDG_CACHE_HOME=str(tmp_path), NUMBA_CACHE_DIR=other, **{MARK: other})
    assert inherited.split() == [expected, expected]


def test_only_the_folders_used_last_are_kept(tmp_path, monkeypatch):
    import numba

    # the call below points this process's numba and environment at tmp_path: undone after
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.delenv(MARK, raising=False)
    monkeypatch.setattr(numba.config, "CACHE_DIR", numba.config.CACHE_DIR)
    root = tmp_path / "cache"
    for k in range(KEEP + 2):
        old = root / f"version{k}"
        old.mkdir(parents=True)
        os.utime(old, (1e9 + k, 1e9 + k))
    (tmp_path / "package").mkdir()
    (tmp_path / "package" / "a.py").write_text("x = 1\n")
    folder = use_versioned_cache(tmp_path / "package", root)
    kept = sorted(p.name for p in root.iterdir())
    assert kept == sorted([folder.name] + [f"version{k}" for k in range(3, KEEP + 2)])
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "mine"))  # the user's setting wins
    assert use_versioned_cache(tmp_path / "package", root) is None
