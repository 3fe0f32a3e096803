"""Restart files: a run killed part-way resumes from its last checkpoint instead of t = 0.

A run at the reference paper's spacing takes hours on a workstation, and a batch job has a wall-time
limit; a power cut, a Ctrl-C, a killed dask worker or a job that hits its limit would
otherwise lose all of it. Every ``every_s`` seconds of wall time the runner writes the whole
run as it stands at the end of a time step: the simulation (particles, cell grid, counters,
the next sample time), the scene set-up with its open boundaries and gauge-depth controller,
the probe recorder with its steady-state detector, and the snapshot writer. A rerun of the
same run (same ``run_id``) loads it and goes on from there; with the same numba thread count
and the same compiled kernels the resumed run is the uninterrupted run, bit for bit
(tests/test_checkpoint.py; kernels compiled afresh and kernels loaded from numba's cache
differ at round-off). Ctrl-C and SIGTERM make the runner write one at the end of the step
under way before it stops (sphflow.run.stop_signals).

The file is a pickle (the run is a graph of Python objects and numpy arrays; a hand-written
format would have to follow every class that holds state). It sits beside the run file as
``<run_id>.checkpoint``, is replaced atomically, and is deleted once the run file is written.
A pickle runs code when loaded: load only checkpoints this package wrote in your own results
folder. A checkpoint is used only if its header matches the run: run_id, checkpoint format, sphflow
version, and a digest of the package's source files, so that a resumed run never mixes two
versions of the code (a changed README does not count; an uncommitted edit of the solver
does). Any other checkpoint is ignored with the reason, and the run starts over.
"""

from __future__ import annotations

import pickle
import sys
from datetime import datetime, timezone
from pathlib import Path

from ..kernel_cache import folder_digest, package_digest
from .runfile import atomic_write, package_versions

#: Bumped whenever what a checkpoint holds changes shape (2: a RunState, sphflow.run.run_state).
FORMAT = 2

#: Default wall seconds between checkpoints: the 4.5 mm pipe bend (360k slots, 92 MB) is
#: written in 0.2 s, so ten minutes costs well under 0.1% and a kill loses at most ten minutes.
DEFAULT_EVERY_S = 600.0

SUFFIX = ".checkpoint"


def checkpoint_path(run_path) -> Path:
    """Where the checkpoint of the run whose file is ``run_path`` lives."""
    run_path = Path(run_path)
    return run_path.with_name(run_path.stem + SUFFIX)


def source_digest() -> str:
    """:func:`folder_digest` of the installed sphflow package, read once per process, when sphflow
    is imported (sphflow.kernel_cache.package_digest, which also names numba's cache folder)."""
    return package_digest()


def _header(run_id: str) -> dict:
    return {"format": FORMAT, "run_id": run_id, "sphflow_version": package_versions()["sphflow_version"],
            "source_digest": source_digest()}


def write_checkpoint(path, run_id: str, payload, **about) -> int:
    """Pickle ``payload`` under a header for ``run_id``, atomically; returns the bytes written.

    ``about`` (simulated time, steps, ...) goes into the header, which :func:`checkpoint_info`
    reads without loading the run. The write goes through a temporary file beside ``path``
    (sphflow.io.runfile.atomic_write), so a kill during it leaves the previous checkpoint.
    """
    header = {**about, **_header(run_id), "written_utc": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")}

    def dump(tmp: Path) -> None:
        with open(tmp, "wb") as out:
            pickle.dump(header, out, protocol=pickle.HIGHEST_PROTOCOL)
            pickle.dump(payload, out, protocol=pickle.HIGHEST_PROTOCOL)

    return atomic_write(path, dump).stat().st_size


def read_checkpoint(path, run_id: str) -> tuple[object | None, str]:
    """(payload, "") for a usable checkpoint of ``run_id``, else (None, why not); never raises.

    "why not" is empty when there is simply no checkpoint.
    """
    path = Path(path)
    if not path.exists():
        return None, ""
    try:
        with open(path, "rb") as src:
            header = pickle.load(src)
            expected = _header(run_id)
            for key, value in expected.items():
                if not isinstance(header, dict) or header.get(key) != value:
                    found = header.get(key) if isinstance(header, dict) else header
                    return None, f"checkpoint {path} ignored: its {key} is {found!r}, this run's is {value!r}"
            return pickle.load(src), ""
    except Exception as err:  # truncated, not a pickle, a class that no longer exists, ...
        return None, f"checkpoint {path} ignored: it cannot be read ({type(err).__name__}: {err})"


def checkpoint_info(path) -> dict | None:
    """The header of the checkpoint at ``path`` (None if there is none or it cannot be read)."""
    try:
        with open(path, "rb") as src:
            header = pickle.load(src)
    except Exception:
        return None
    return header if isinstance(header, dict) else None


def remove_checkpoint(path) -> None:
    try:
        Path(path).unlink(missing_ok=True)
    except OSError as err:  # a stale checkpoint costs disk, never a result
        print(f"sphflow: checkpoint {path} not removed ({err})", file=sys.stderr)


__all__ = ["FORMAT", "DEFAULT_EVERY_S", "SUFFIX", "folder_digest", "source_digest", "checkpoint_path", "write_checkpoint", "read_checkpoint",
           "checkpoint_info", "remove_checkpoint"]
