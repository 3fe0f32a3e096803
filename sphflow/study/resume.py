"""Which runs of a study still need computing: a run is done when its run file is complete.

A study folder is the only state a sweep keeps. Because every run file is named by its
run_id and written atomically, looking at ``runs/<run_id>.nc`` tells whether that run is
done (complete), never started or interrupted (missing), or damaged (corrupt): a rerun after
a crash, a kill or a lost worker needs no journal. Complete results are never overwritten
unless the user asks (``--force``); ``--retry-failed`` re-runs complete runs whose flow class
is "unstable" (a physically failed run is a result, so it is kept until asked).

An interrupted run may have left a checkpoint beside its (missing) run file; running it again
resumes from there (sphflow.io.checkpoint), and the dry run says so.

A run already complete in another study under the same results folder has, by content
addressing, exactly the same parameters; it is copied instead of recomputed.

A run whose lock file another live process holds, here or in another study's folder, is being
computed there (sphflow.study.lock): it is left alone ("elsewhere"), even with ``--force``.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from ..diagnostics.classify import UNSTABLE, class_name
from ..io.checkpoint import checkpoint_info, checkpoint_path
from ..io.runfile import INFLOW_2D, read_summary, run_file_status
from .lock import held_by_other, lock_path

#: The action (and outcome) of a run another process is computing: left alone here.
ELSEWHERE = "elsewhere"


@dataclass(frozen=True)
class StudyFolders:
    """Where a study's files go: ``<out>/<study>/{runs,logs}/``, ``study.nc``, ``onset.nc``."""

    root: Path

    @property
    def runs(self) -> Path:
        return self.root / "runs"

    @property
    def logs(self) -> Path:
        return self.root / "logs"

    @property
    def study_file(self) -> Path:
        return self.root / "study.nc"

    @property
    def onset_file(self) -> Path:
        return self.root / "onset.nc"

    def run_path(self, run_id: str) -> Path:
        return self.runs / f"{run_id}.nc"

    def log_path(self, run_id: str) -> Path:
        return self.logs / f"{run_id}.log"

    def create(self) -> None:
        self.runs.mkdir(parents=True, exist_ok=True)
        self.logs.mkdir(parents=True, exist_ok=True)


@dataclass(frozen=True)
class Decision:
    """What to do with one run: "run" it, "skip" it (complete here), "reuse" another study's file,
    or leave it to the process computing it ("elsewhere": it holds the run's lock)."""

    action: str
    reason: str
    flow_class: int | None = None
    source: Path | None = None
    overwrite: bool = False
    """Whether the run may replace a complete file (--force, or --retry-failed on an unstable run)."""


def read_flow_class(path: Path) -> int | None:
    """The flow class of a complete run file (:attr:`sphflow.io.runfile.RunSummary.flow_class`;
    None if it cannot be read). A 2D inflow test has no flow class: it is unstable when it
    failed numerically, else None."""
    return _outcome(path)[0]


def _outcome(path: Path) -> tuple[int | None, str]:
    """A complete file's flow class (None if it cannot be read) and its outcome in words: the
    class's name, or that it is a 2D inflow test."""
    try:
        summary = read_summary(path)
    except (OSError, ValueError):
        return None, class_name(None)
    if summary.flow_class is None and summary.run_kind == INFLOW_2D:
        return None, "2D inflow test"
    return summary.flow_class, class_name(summary.flow_class)


def decide(folders: StudyFolders, run_id: str, *, force: bool = False, retry_failed: bool = False,
           elsewhere: list[Path] = ()) -> Decision:
    """Decide one run from the files on disk (see the module docstring for the rules)."""
    path = folders.run_path(run_id)
    holder = held_by_other(path)
    if holder is not None:
        return Decision(ELSEWHERE, f"in progress elsewhere: {holder.describe()} holds {lock_path(path)}")
    if force:
        return Decision("run", "forced (--force)", overwrite=True)
    state, why = run_file_status(path)
    if state == "complete":
        flow_class, what = _outcome(path)
        if retry_failed and flow_class == UNSTABLE:
            return Decision("run", "unstable before (--retry-failed)", flow_class, overwrite=True)
        return Decision("skip", f"complete ({what})", flow_class)
    for other in elsewhere:
        candidate = other / f"{run_id}.nc"
        holder = held_by_other(candidate)
        if holder is not None:
            return Decision(ELSEWHERE, f"in progress elsewhere, in study {other.parent.name}: {holder.describe()} "
                                       f"holds {lock_path(candidate)}")
        if run_file_status(candidate)[0] == "complete":
            flow_class, what = _outcome(candidate)
            if retry_failed and flow_class == UNSTABLE:
                continue
            return Decision("reuse", f"complete in {other.parent.name} ({what})", flow_class,
                            candidate)
    reason = "missing" if state == "missing" else f"corrupt: {why}"
    info = checkpoint_info(checkpoint_path(path))
    if info and "simulated_time_s" in info:
        reason += f"; resumes from its checkpoint at t = {info['simulated_time_s']:.3g} s"
    return Decision("run", reason)


def other_studies(out: Path, folders: StudyFolders) -> list[Path]:
    """The runs/ folders of the other studies under the same results folder."""
    if not out.is_dir():
        return []
    mine = folders.runs.resolve() if folders.runs.exists() else None
    found = []
    for runs in sorted(out.glob("*/runs")):
        if runs.is_dir() and (mine is None or runs.resolve() != mine):
            found.append(runs)
    return found


def reuse(decision: Decision, folders: StudyFolders, run_id: str) -> None:
    """Copy a complete run file (and its log) from another study, atomically."""
    folders.create()
    _copy_atomic(decision.source, folders.run_path(run_id))
    log = decision.source.parent.parent / "logs" / f"{run_id}.log"
    if log.is_file():
        _copy_atomic(log, folders.log_path(run_id))


def _copy_atomic(source: Path, target: Path) -> None:
    tmp = target.with_name(f".{target.name}.{os.getpid()}.copy.tmp")
    try:
        shutil.copyfile(source, tmp)
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)


__all__ = ["ELSEWHERE", "StudyFolders", "Decision", "read_flow_class", "decide", "other_studies", "reuse"]
