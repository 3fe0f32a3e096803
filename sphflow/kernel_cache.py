"""Where numba keeps sphflow's compiled kernels: one folder per version of the source.

The kernels are ``@njit(cache=True)``. numba checks a cached function against the modification
time of its own source file only, not against the files of the functions it inlines or calls:
``pair_list.list_sources`` inlines ``block_scan.scan_row``, ``pair_loop.symmetric_rates`` the
kernel of ``kernels.py``, and after an edit or an update of such a module alone (a ``git
pull`` over an editable install) the cached caller goes on running the old code, silently
(tests/test_kernel_cache.py shows it with numba's own cache folders).

So, unless the user set ``NUMBA_CACHE_DIR``, sphflow points numba at
``<user cache>/sphflow/numba/<digest>``, the digest being that of every .py file of the package
(:func:`folder_digest`, the one resumed runs check their checkpoints against): any change of any
source file gets a folder of its own, and the kernels compile afresh once. The KEEP folders used
last stay (a few MB each), older ones are removed. Where the user cache cannot be written,
numba's own default (``__pycache__`` beside each module) is left as is.

numba reads ``NUMBA_CACHE_DIR`` when it is imported, so sphflow sets that variable (and
``numba.config.CACHE_DIR`` where numba was imported first). Processes started from this one
inherit it; :data:`MARK` tells them it was sphflow's choice, not the user's, so that each
sphflow process (a dask worker, a batch job started after an update) takes its own version's
folder.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
from functools import lru_cache
from pathlib import Path

#: Versions of the compiled kernels kept (a folder is about 6 MB).
KEEP = 4
#: Set beside NUMBA_CACHE_DIR to the folder sphflow chose: a NUMBA_CACHE_DIR equal to it was
#: inherited from a sphflow process, not set by the user.
MARK = "SPHFLOW_NUMBA_CACHE_DIR"


def folder_digest(folder) -> str:
    """sha256 (first 16 hex digits) of the names and contents of the .py files under ``folder``."""
    folder = Path(folder)
    digest = hashlib.sha256()
    for path in sorted(folder.rglob("*.py")):
        digest.update(path.relative_to(folder).as_posix().encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


@lru_cache(maxsize=1)
def package_digest() -> str:
    """:func:`folder_digest` of this sphflow package, read once per process: when sphflow is
    imported (:func:`use_versioned_cache`), so that a source file edited while a long run goes
    on does not pass for the code it runs; resumed runs check their checkpoints against it too."""
    return folder_digest(Path(__file__).resolve().parent)


def user_cache_root() -> Path:
    """``$XDG_CACHE_HOME/sphflow/numba`` (``~/.cache`` when unset)."""
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "sphflow" / "numba"


def use_versioned_cache(package=None, root=None, keep: int = KEEP) -> Path | None:
    """Point numba's cache at ``root/<folder_digest(package)>`` (module docstring; ``package``
    None: this one, :func:`package_digest`) and return
    that folder; None, changing nothing, when the user set ``NUMBA_CACHE_DIR`` or the folder
    cannot be made. Must run before the kernels' modules are imported: numba picks a function's
    cache folder when it decorates it."""
    try:  # first, whatever the user chose: the digest is the code this process runs
        digest = package_digest() if package is None else folder_digest(package)
    except OSError:
        return None
    chosen = os.environ.get("NUMBA_CACHE_DIR")
    if chosen and chosen != os.environ.get(MARK):
        return None
    root = Path(root) if root is not None else user_cache_root()
    try:
        folder = root / digest
        folder.mkdir(parents=True, exist_ok=True)
        os.utime(folder)  # the folders used last are the ones kept
    except OSError:
        return None
    os.environ["NUMBA_CACHE_DIR"] = os.environ[MARK] = str(folder)
    numba = sys.modules.get("numba")
    if numba is not None:  # imported before sphflow: its configuration has been read already
        numba.config.CACHE_DIR = str(folder)
    _remove_old_versions(root, keep)
    return folder


def _remove_old_versions(root: Path, keep: int) -> None:
    """Remove all but the ``keep`` folders under ``root`` used last; a folder another process
    removes or uses meanwhile is left to it (a lost cache costs a compile, never a result)."""
    try:
        folders = sorted((p for p in root.iterdir() if p.is_dir()), key=lambda p: p.stat().st_mtime, reverse=True)
    except OSError:
        return
    for old in folders[keep:]:
        shutil.rmtree(old, ignore_errors=True)
