"""The run kinds, and the one lookup from a configuration to the kind that runs it.

A run kind is what sphflow does with a scene that has a run file: a conduit run (pipe bend,
straight pipe: the probes, the flow class, the wave angles) or the reference paper's 2D inflow test
(channel_2d: bouncing at the inflow). Everything that differs between the kinds on the way
from a configuration to a printed answer is a field of :class:`RunKind`, so that ``sphflow
run``, a study's checks and :func:`run_one` ask the kind instead of testing the scene. A new
kind is one more entry in :data:`RUN_KINDS`.

The run file records its kind (the ``run_kind`` attribute, sphflow.io.runfile); what a file
of each kind must hold to be complete (:attr:`RunKind.required_variables`) and which results
a study gathers from it are io's tables, keyed by that name, because the readers of run files
(io, study resume, the report) work from the file alone, without this package.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import xarray as xr

from ..config import ConfigError, RunConfig
from .inflow_2d import run_inflow_one
from ..io.checkpoint import DEFAULT_EVERY_S as DEFAULT_CHECKPOINT_EVERY_S
from ..io.runfile import CONDUIT, INFLOW_2D, REQUIRED_BY_KIND
from .conduit import run_conduit
from .summaries import conduit_summary_lines, conduit_warnings, inflow_summary_lines, inflow_warnings


@dataclass(frozen=True)
class RunKind:
    """One kind of run: the scenes it runs, how, and how its answer is summed up."""

    name: str
    """The run file's ``run_kind`` attribute (sphflow.io.runfile)."""
    title: str
    """What a run of this kind is, for messages: "a conduit run"."""
    scenes: tuple[str, ...]
    """Names of the scenes (``scene.name``) run as this kind."""
    run: Callable[..., str]
    """Runs a configuration and writes its run file, with :func:`run_one`'s arguments; returns
    the outcome (a conduit run's flow class; an inflow test's "stable" or "unstable")."""
    summary_lines: Callable[[xr.Dataset, str], list[str]]
    """(run file dataset, outcome) -> the lines ``sphflow run`` prints."""
    warnings: Callable[[xr.Dataset, str, RunConfig], list[str]]
    """(run file dataset, outcome, configuration) -> what ``sphflow run`` warns about on stderr."""

    @property
    def required_variables(self) -> tuple[str, ...]:
        """The variables a complete run file of this kind holds (sphflow.io.runfile.REQUIRED_BY_KIND)."""
        return REQUIRED_BY_KIND[self.name]


CONDUIT_RUN = RunKind(CONDUIT, "a conduit run", ("pipe_bend", "straight_pipe"), run_conduit,
                      conduit_summary_lines, conduit_warnings)
INFLOW_2D_RUN = RunKind(INFLOW_2D, "a 2D inflow test", ("channel_2d",), run_inflow_one,
                        inflow_summary_lines, inflow_warnings)

#: Every run kind by its name.
RUN_KINDS = {kind.name: kind for kind in (CONDUIT_RUN, INFLOW_2D_RUN)}


def run_kind_of(config: RunConfig) -> RunKind:
    """The kind that runs ``config``'s scene; a ConfigError, before any compute, for a scene
    without a run file (the verification scenes, run with ``sphflow check``)."""
    for kind in RUN_KINDS.values():
        if config.scene.name in kind.scenes:
            return kind
    scenes = [scene for kind in RUN_KINDS.values() for scene in kind.scenes]
    allowed = f"{', '.join(scenes[:-1])} or {scenes[-1]}" if len(scenes) > 1 else scenes[0]
    kinds = " or ".join(kind.title for kind in RUN_KINDS.values())
    raise ConfigError(f"scene.name = {config.scene.name!r} is not allowed here: allowed {allowed}, the scenes with a "
                      f"run file ({kinds}); the other verification scenes run with `sphflow check`")


def run_one(config: RunConfig, run_path, log_path=None, reference_profile=None,
            progress: bool = False, allow_unsafe=(), gauge_cache=None,
            checkpoint_every: float = DEFAULT_CHECKPOINT_EVERY_S, resume: bool = True) -> str:
    """Run ``config`` by its kind, write its netCDF file at ``run_path``, return its outcome:
    the flow class name of a conduit run, "stable" or "unstable" for a 2D inflow test.

    What ``sphflow run``, the study executors and cluster jobs call. ``allow_unsafe`` lets
    named safety checks of :func:`sphflow.config.validate` pass (the stability study's too-low
    speed of sound); it is recorded in the run file. The summary is appended to ``log_path``
    with the run's progress as it goes (sphflow.io.runlog), so that a long run can be followed
    and the record of earlier attempts survives a retry. ``gauge_cache`` is the folder of
    matched buffer columns (default: ``gauge_cache`` beside the run file; see
    sphflow.io.gauge_cache).

    Every ``checkpoint_every`` seconds of wall time (0: never) a conduit run is checkpointed
    beside its file; with ``resume`` a checkpoint of the same run left by a killed attempt is
    picked up and the run goes on from it (sphflow.io.checkpoint). ``wall_time_s`` then counts
    the wall time of the work kept, and ``resumed_at_s`` lists the simulated times it resumed
    at. Ctrl-C and SIGTERM stop the run at the end of a step, after a checkpoint. A 2D inflow
    test has no reference profile, gauge cache or checkpoint: it takes those arguments and
    leaves them unused.
    """
    return run_kind_of(config).run(config, run_path, log_path, reference_profile, progress, allow_unsafe,
                                   gauge_cache, checkpoint_every, resume)


__all__ = ["RunKind", "CONDUIT_RUN", "INFLOW_2D_RUN", "RUN_KINDS", "run_kind_of", "run_one"]
