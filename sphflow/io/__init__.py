"""Files a run and a study leave behind: netCDF run files, the study file, VTK snapshots.

The layout of the netCDF files is the contract in docs/run_file_schema.md; every stage after
the simulation reads these files alone.
"""

from sphflow.io.runfile import (
    REQUIRED_VARIABLES,
    RUN_STATUSES,
    SECTION_KINDS,
    SIDES,
    atomic_write,
    build_run_dataset,
    RunSummary,
    read_run_file,
    read_summary,
    run_file_status,
    write_run_file,
)
from sphflow.io.studyfile import (
    aggregate_runs,
    axis_name,
    read_study_file,
    unstack_onto,
    write_study_file,
)
from sphflow.io.vtk import SnapshotSeries, write_vtu

__all__ = [
    "SECTION_KINDS",
    "SIDES",
    "REQUIRED_VARIABLES",
    "RUN_STATUSES",
    "atomic_write",
    "build_run_dataset",
    "write_run_file",
    "read_run_file",
    "run_file_status",
    "RunSummary",
    "read_summary",
    "aggregate_runs",
    "axis_name",
    "write_study_file",
    "read_study_file",
    "unstack_onto",
    "write_vtu",
    "SnapshotSeries",
]
