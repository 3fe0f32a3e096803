"""Speed against accuracy: what each resolution / numerics choice costs and what it buys.

For every numerics axis a study sweeps (``numerics.*`` and ``fluid.sound_speed``), the runs
varying only that axis (others at base, as in :mod:`sensitivity`) are plotted as cost
(wall time [s]; particle-steps, the machine-independent cost, in a second panel) against
error, one point per run, with the Pareto front (no other run is both cheaper and more
accurate) marked.

The error is CV(RMSE) of the inner-wall profile (:mod:`accuracy`, its reference named in
the caption) when any run of the study has one; otherwise, for the seed's calibration case,
|β − β_ref| with β_ref = 22.5° measured (seed Fig. 7); otherwise there is no error measure
and the chart is not drawn (the report says so).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.ticker import NullFormatter

from .accuracy import Accuracy
from .collect import Study
from .figures import MEASURED_BETA_DEG, SavedFigure, is_calibration_case, new_figure, save_figure, slug
from .sensitivity import one_at_a_time, parameter_text
from .tables import Column, Table


def pareto_front(cost, error) -> np.ndarray:
    """Boolean mask of the points no other point dominates, minimising both cost and error.

    A point is dominated when another is no worse in both and strictly better in one.
    Points with a NaN coordinate are never on the front (and never dominate). Equal points
    are all kept.
    """
    cost, error = np.asarray(cost, dtype=float), np.asarray(error, dtype=float)
    ok = np.isfinite(cost) & np.isfinite(error)
    front = ok.copy()
    for i in np.flatnonzero(ok):
        others = ok.copy()
        others[i] = False
        dominated = others & (cost <= cost[i]) & (error <= error[i]) & ((cost < cost[i]) | (error < error[i]))
        front[i] = not dominated.any()
    return front


def numerics_axes(study: Study) -> list[str]:
    """Swept parameters that are resolution or numerics choices rather than flow conditions."""
    return [p for p in study.swept if p.startswith("numerics.") or p == "fluid.sound_speed"]


@dataclass
class ErrorMeasure:
    """Per-run error values, their axis label and how they were obtained."""

    values: pd.Series
    label: str
    description: str
    reasons: pd.Series  # why a run has no error value ('' where it has one)


def error_measure(study: Study, acc: Accuracy) -> ErrorMeasure | None:
    """CV(RMSE) [%] if any run has one, else |β − 22.5°| for the calibration case, else None."""
    cv = acc.cv
    if np.isfinite(cv).any():
        return ErrorMeasure(100 * cv, "CV(RMSE) [%]",
                            f"error = CV(RMSE) of the inner-wall profile (seed Eq. 13). {acc.caption()}",
                            acc.reason)
    table = study.table
    if "scene.h0_over_D" in table and "scene.froude" in table and all(
            is_calibration_case(h, f) for h, f in zip(table["scene.h0_over_D"], table["scene.froude"])):
        if np.isfinite(table["beta"]).any():
            reasons = pd.Series(np.where(np.isfinite(table["beta"]), "", "no β: the wave never reached the "
                                         "crown, or the run did not complete"), index=table.index)
            return ErrorMeasure((table["beta"] - MEASURED_BETA_DEG).abs(), "|β − β_ref| [°]",
                                f"error = |β − β_ref| with β_ref = {MEASURED_BETA_DEG}° measured in the "
                                "calibration experiment (seed Fig. 7); no CV(RMSE) was available.", reasons)
    return None


def _labels_by_point(cost, error, values, axis: str) -> dict:
    """One label per distinct (cost, error) point, naming every run on it ('; '-joined), so that
    coinciding runs do not print over each other."""
    labels: dict = {}
    for c, e, v in zip(cost, error, values):
        key = (float(c), float(e))
        labels[key] = f"{labels[key]}; {parameter_text(axis, v)}" if key in labels else parameter_text(axis, v)
    return labels


def cost_accuracy_figure(study: Study, axis: str, err: ErrorMeasure, folder: Path) -> SavedFigure:
    """Two panels (wall time, particle-steps) of cost vs error for the runs along ``axis``."""
    rows = one_at_a_time(study, axis)
    error = err.values.reindex(rows.index).to_numpy(float)
    fig, axes = new_figure(9.6, 4.0, ncols=2, sharey=True)
    missing = []
    for ax, cost_key, xlabel in ((axes[0], "wall_time_s", "wall time [s]"),
                                 (axes[1], "particle_steps", "particle-steps [-]")):
        cost = rows[cost_key].to_numpy(float)
        cost = np.where(cost > 0, cost, np.nan)  # a zero or negative cost means "not recorded"
        ok = np.isfinite(cost) & np.isfinite(error)
        front = pareto_front(cost, error)
        ax.scatter(cost[ok & ~front], error[ok & ~front], marker="o", color="#56B4E9", label="run", zorder=3)
        no_error = np.isfinite(cost) & ~np.isfinite(error)
        if no_error.any():  # cost known, error not (unstable or no profile): marked on the top edge
            ax.plot(cost[no_error], np.full(no_error.sum(), 0.97), "x", color="#777777", ms=8,
                    transform=ax.get_xaxis_transform(), clip_on=False, label="no error value", zorder=3)
            for c, v in zip(cost[no_error], rows[axis].to_numpy()[no_error]):
                ax.annotate(parameter_text(axis, v), (c, 0.97), xycoords=("data", "axes fraction"),
                            textcoords="offset points", xytext=(5, -10), fontsize=7, color="#777777")
        ax.scatter(cost[front], error[front], marker="*", s=140, color="#D55E00", label="Pareto front", zorder=4)
        order = np.argsort(cost[front])
        ax.plot(cost[front][order], error[front][order], "-", color="#D55E00", lw=1, zorder=2)
        for (c, e), text in _labels_by_point(cost[ok], error[ok], rows[axis].to_numpy()[ok], axis).items():
            ax.annotate(text, (c, e), textcoords="offset points", xytext=(5, 4), fontsize=7)
        finite = np.isfinite(cost)
        if finite.sum() > 1 and np.all(cost[finite] > 0) and cost[finite].max() > 10 * cost[finite].min():
            ax.set_xscale("log")  # costs spanning a decade or more (Δp0 sweeps: cost ~ Δp0^-4)
            ax.xaxis.set_minor_formatter(NullFormatter())
        ax.margins(x=0.12, y=0.12)
        ax.set_xlabel(xlabel)
        ax.grid(alpha=0.3)
        missing += [rid for rid, good in zip(rows.index, ok) if not good]
        if not ok.any():
            ax.text(0.5, 0.5, "no run with both cost and error", ha="center", va="center", transform=ax.transAxes)
    axes[0].set_ylabel(err.label)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"{study.name}: cost vs error along {axis}", fontsize=10)
    caption = (f"{study.name}: speed vs accuracy along {axis} (one point per run, Pareto front starred). "
               f"{err.description}")
    if missing:
        caption += (f" Without an error value (× on the top edge where the cost is known): "
                    f"{', '.join(sorted(set(missing)))}; the table gives the reasons.")
    stem = f"{slug(study.name)}_cost_vs_error_{axis.split('.')[-1]}"
    return save_figure(fig, folder, stem, caption)


def cost_accuracy_table(study: Study, axis: str, err: ErrorMeasure) -> Table:
    rows = one_at_a_time(study, axis)
    error = err.values.reindex(rows.index).to_numpy(float)
    front_t = pareto_front(rows["wall_time_s"], error)
    front_p = pareto_front(rows["particle_steps"], error)
    out = []
    for i, (rid, row) in enumerate(rows.iterrows()):
        out.append({"value": parameter_text(axis, row[axis]), "wall_time_s": row["wall_time_s"],
                    "particle_steps": row["particle_steps"], "error": error[i],
                    "pareto_time": "yes" if front_t[i] else "no", "pareto_steps": "yes" if front_p[i] else "no",
                    "why": err.reasons.get(rid, "") if not np.isfinite(error[i]) else "", "run_id": rid})
    columns = [Column("value", axis, latex="", fmt=""), Column("wall_time_s", "wall time [s]", fmt=".1f"),
               Column("particle_steps", "particle-steps", fmt=".3g"), Column("error", err.label, fmt=".2f"),
               Column("pareto_time", "Pareto (wall time)"), Column("pareto_steps", "Pareto (particle-steps)")]
    if any(r["why"] for r in out):
        columns.append(Column("why", "why no error value", empty=""))
    columns.append(Column("run_id", "run_id", "run\\_id"))
    return Table(name=f"{slug(study.name)}_cost_vs_error_{axis.split('.')[-1]}",
                 caption=f"{study.name}: cost and error along {axis}. {err.description}", columns=columns,
                 rows=out)


__all__ = ["pareto_front", "numerics_axes", "ErrorMeasure", "error_measure", "cost_accuracy_figure",
           "cost_accuracy_table"]
