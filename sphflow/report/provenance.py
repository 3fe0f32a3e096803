"""Provenance: which runs the report is built from, with which code, at what cost.

Everything comes from the run-file attributes (``run_id``, ``sphflow_version``,
``numba_version``, ``numpy_version``, ``git_commit``, ``wall_time_s``, ...) and, for runs
without a run file, from the study file's row; nothing is looked up on the machine that
builds the report except the report's own sphflow version, stated separately.
"""

from __future__ import annotations

import pandas as pd

from ..diagnostics.classify import class_name
from .tables import Column, Table

VERSION_KEYS = ("sphflow_version", "numba_version", "numpy_version", "git_commit")


def provenance_table(runs: pd.DataFrame) -> Table:
    """Runs, their outcome and what they cost."""
    rows = [{"study": r.get("study"), "run_id": r.get("run_id"), "case": r.get("case"), "status": r.get("status"),
             "flow_class": class_name(r.get("flow_class")), "failure_reason": r.get("failure_reason"),
             "wall_time_s": r.get("wall_time_s"), "particles": r.get("particles"), "steps": r.get("steps"),
             "particle_steps": r.get("particle_steps")} for r in runs.to_dict("records")]
    columns = [Column("study", "study"), Column("run_id", "run_id", "run\\_id"), Column("case", "case"),
               Column("status", "status"), Column("flow_class", "flow class"),
               Column("wall_time_s", "wall time [s]", fmt=".1f"), Column("particles", "particles", fmt=".0f"),
               Column("steps", "steps", fmt=".0f"), Column("particle_steps", "particle-steps", fmt=".3g"),
               Column("failure_reason", "failure reason", empty="")]
    return Table(name="provenance_runs", caption="Runs in this report: outcome and cost, from their run-file "
                 "attributes (study-file row where there is no run file).", columns=columns, rows=rows)


def versions_table(runs: pd.DataFrame) -> Table:
    """Which code produced each run."""
    rows = [{"run_id": r.get("run_id"), **{k: r.get(k) for k in VERSION_KEYS}, "date_created": r.get("date_created")}
            for r in runs.to_dict("records")]
    columns = [Column("run_id", "run_id", "run\\_id"), Column("sphflow_version", "sphflow"),
               Column("numba_version", "numba"), Column("numpy_version", "numpy"),
               Column("git_commit", "git commit", fmt=lambda v: str(v)[:12]),
               Column("date_created", "created (UTC)")]
    return Table(name="provenance_versions", caption="Code versions per run, from the run-file attributes.",
                 columns=columns, rows=rows,
                 notes=["– here means the run has no run file, so its versions are not recorded."])


def versions_summary(runs: pd.DataFrame) -> list[str]:
    """One sentence per version attribute: the distinct values and how many runs have each."""
    lines = []
    for key in VERSION_KEYS:
        values = runs[key].fillna("").astype(str) if key in runs else pd.Series(dtype=str)
        counts = values[values != ""].value_counts()
        missing = int((values == "").sum())
        text = ", ".join(f"{v} ({_runs(n)})" for v, n in counts.items()) or "not recorded"
        if missing and not counts.empty:
            text += f"; not recorded for {_runs(missing)}"
        lines.append(f"{key}: {text}.")
    return lines


def _runs(n: int) -> str:
    return f"{n} run" if n == 1 else f"{n} runs"


__all__ = ["provenance_table", "versions_table", "versions_summary"]
