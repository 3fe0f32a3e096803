"""Production runs, one module per run kind (sphflow.run.kinds): a study's run goes scene ->
simulation -> probes -> run file here, never through verification code (sphflow.checks).

- ``conduit``: a pipe-bend or straight-pipe run, with its parts ``recorder`` (the probe record
  and steadiness), ``run_state`` (what a checkpoint holds), ``checkpoint_timing``,
  ``stop_signals``, ``snapshots`` (VTK), ``progress`` and ``results`` (the run file's dataset);
- ``inflow_2d``: the reference paper's 2D inflow test (a channel_2d scene) as a study's run;
- ``summaries``: what ``sphflow run`` prints about a finished run of each kind.

:func:`run_one` runs any configuration with a run file by its kind.
"""

from .kinds import RUN_KINDS, RunKind, run_kind_of, run_one

__all__ = ["RUN_KINDS", "RunKind", "run_kind_of", "run_one"]
