"""Studies: study files -> content-addressed runs -> an executor -> study.nc.

* :mod:`.spec` reads a study file (grids, cases, an onset search) into validated RunSpecs;
  its docstring documents the TOML format.
* :mod:`.resume` decides from the files on disk what still has to run.
* :mod:`.executors` runs tasks serially or on dask.distributed.
* :mod:`.onset` is the adaptive bracket-and-bisect search of the helical-flow onset.
* :mod:`.sweep` joins them and writes study.nc (and onset.nc); :mod:`.cli` is ``sphflow sweep``.
"""

from .executors import DaskExecutor, RunOutcome, RunTask, SerialExecutor, execute_run
from .onset import OnsetResult, OnsetSearch
from .spec import OnsetSettings, RunSpec, Study, StudyError, load_study, select_runs
from .sweep import SweepResult, sweep

__all__ = ["load_study", "Study", "RunSpec", "OnsetSettings", "StudyError", "select_runs",
           "sweep", "SweepResult", "SerialExecutor", "DaskExecutor", "RunTask", "RunOutcome", "execute_run",
           "OnsetSearch", "OnsetResult"]
