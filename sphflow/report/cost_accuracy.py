"""Speed against accuracy: what each resolution / numerics choice costs and what it buys.

For every numerics axis a study sweeps (``numerics.*`` and ``fluid.sound_speed``), the runs
varying only that axis (others at the study's base, as in :mod:`sensitivity`) are plotted as
cost against error, one point per run, with the Pareto front (no other run is both cheaper
and more accurate) marked. The first panel's cost is **particle-steps**, which compares across
machines; the second's is the wall time, which holds only for the machine and load it was
measured under. A run's wall time is not a clean measure when the run resumed from a
checkpoint (``resumed_at_s`` non-empty: the time of the attempts it lost is not in it, and
start-up is counted again) or shared its cores (its process's CPU time ``cpu_time_s`` under
:data:`CLEAN_CPU_SHARE` of ``wall_time_s`` x ``numba_threads``): such a run gets a hollow
marker in the wall-time panel and the caption says why.

The error is CV(RMSE) of the inner-wall profile (:mod:`accuracy`, its reference named in
the caption) when any run of the study has one; otherwise, for the reference paper's
calibration case, |β_invert − 22.5°| with 22.5° measured (the paper's Fig. 7); otherwise there
is no error measure and the chart is not drawn (the report says so). The run a CV(RMSE) is
measured against scores 0 by construction: it is drawn as the reference, apart from the
other runs, and never counts as a point of the Pareto front.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.ticker import NullFormatter

from .accuracy import Accuracy
from .collect import StudyResults
from .figures import MEASURED_BETA_DEG, SavedFigure, is_calibration_case, new_figure, save_figure, slug
from .sensitivity import one_at_a_time, parameter_text
from .tables import Column, Table

CLEAN_CPU_SHARE = 0.75
"""A run whose process had less CPU time than this share of wall time x numba threads did not
have its cores to itself (alone, the threads keep their cores busy, spinning between loops)."""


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


def numerics_axes(study: StudyResults) -> list[str]:
    """Swept parameters that are resolution or numerics choices rather than flow conditions."""
    return [p for p in study.swept if p.startswith("numerics.") or p == "fluid.sound_speed"]


@dataclass
class ErrorMeasure:
    """Per-run error values, their axis label and how they were obtained."""

    values: pd.Series
    label: str
    description: str
    reasons: pd.Series  # why a run has no error value ('' where it has one)
    references: set = field(default_factory=set)
    """Runs the error is measured against (0 by construction): drawn as the reference, never on the front."""
    reference_words: str = "reference run"
    """How the caption and legend name them: 'α = 0 at the same spacing', 'finest complete run', ..."""


def error_measure(study: StudyResults, acc: Accuracy) -> ErrorMeasure | None:
    """CV(RMSE) [%] if any run has one, else |β_invert − 22.5°| for the calibration case, else None."""
    cv = acc.cv
    if np.isfinite(cv).any():
        kinds = set(acc.reference_kind.values())
        words = ("α = 0 at the same spacing" if kinds == {"same spacing"} and all(
                    _alpha_of(study, rid) == 0.0 for rid in acc.reference_runs())
                 else "the smallest α at the same spacing" if kinds == {"same spacing"}
                 else "the finest complete run" if kinds == {"finest run"}
                 else "the study's base setting" if kinds == {"base setting"} else "reference run")
        return ErrorMeasure(100 * cv, "CV(RMSE) [%]",
                            f"error = CV(RMSE) of the inner-wall profile (the reference paper's Eq. 13). "
                            f"{acc.caption()}", acc.reason, references=acc.reference_runs(), reference_words=words)
    table = study.table
    beta = table["beta_invert"] if "beta_invert" in table else pd.Series(np.nan, index=table.index)
    if "scene.h0_over_D" in table and "scene.froude" in table and all(
            is_calibration_case(h, f) for h, f in zip(table["scene.h0_over_D"], table["scene.froude"])):
        if np.isfinite(beta).any():
            reasons = pd.Series(np.where(np.isfinite(beta), "", "no β_invert: the wave never came down to the "
                                         "invert in the bend, the run did not complete, or its file predates "
                                         "β_invert"), index=table.index)
            return ErrorMeasure((beta - MEASURED_BETA_DEG).abs(), "|β_invert − 22.5°| [°]",
                                f"error = |β_invert − {MEASURED_BETA_DEG:g}°|, β_invert the section where the "
                                f"wave reaches the invert and {MEASURED_BETA_DEG:g}° the reference paper's "
                                "measurement in the calibration experiment (its Fig. 7); no CV(RMSE) was available.",
                                reasons)
    return None


def _alpha_of(study: StudyResults, rid: str) -> float:
    try:
        return float(study.table.at[rid, "numerics.alpha"])
    except (KeyError, TypeError, ValueError):
        return math.nan


def wall_time_quality(study: StudyResults, rids) -> pd.Series:
    """Per run: '' when its wall time is a clean measure, else why not ('resumed at t = 0.81 s',
    'shared its cores: CPU 48% of wall time x 2 threads'), or 'not recorded' when the run file
    holds neither a resumption record nor its CPU time (files written before cpu_time_s)."""
    out = {}
    for rid in rids:
        ds = study.datasets.get(rid)
        if ds is None:
            out[rid] = "not recorded (no run file)"
            continue
        try:
            resumed = json.loads(str(ds.attrs.get("resumed_at_s", "") or "[]"))
        except json.JSONDecodeError:
            resumed = []
        if resumed:
            out[rid] = "resumed from a checkpoint at t = " + ", ".join(f"{float(t):.2g}" for t in resumed) + " s"
            continue
        cpu, threads = ds.attrs.get("cpu_time_s"), ds.attrs.get("numba_threads")
        wall = float(ds.attrs.get("wall_time_s", math.nan))
        try:
            share = float(cpu) / (wall * float(threads))
        except (TypeError, ValueError, ZeroDivisionError):
            out[rid] = "not recorded" if "resumed_at_s" not in ds.attrs else "CPU time not recorded"
            continue
        if not math.isfinite(share):
            out[rid] = "CPU time not recorded"
        elif share < CLEAN_CPU_SHARE:
            out[rid] = f"shared its cores: CPU time {share:.0%} of wall time x {int(float(threads))} threads"
        else:
            out[rid] = ""
    return pd.Series(out, dtype=object)


def _labels_by_point(cost, error, values, axis: str) -> dict:
    """One label per distinct (cost, error) point, naming every run on it ('; '-joined), so that
    coinciding runs do not print over each other."""
    labels: dict = {}
    for c, e, v in zip(cost, error, values):
        key = (float(c), float(e))
        labels[key] = f"{labels[key]}; {parameter_text(axis, v)}" if key in labels else parameter_text(axis, v)
    return labels


PANELS = (("particle_steps", "particle-steps [-] (compares across machines)"),
          ("wall_time_s", "wall time [s] (this machine, as run)"))


def _panel(ax, rows: pd.DataFrame, axis: str, cost_key: str, error: np.ndarray, err: ErrorMeasure,
           quality: pd.Series | None) -> tuple[list[str], int]:
    """One cost-vs-error panel; returns the runs without a point and the power of ten the cost
    is drawn in (particle-steps in 10⁹, say, so that no offset label crowds the axis label)."""
    values = rows[axis].to_numpy()
    cost = rows[cost_key].to_numpy(float)
    cost = np.where(cost > 0, cost, np.nan)  # a zero or negative cost means "not recorded"
    scale = _thousands(cost) if cost_key == "particle_steps" else 0
    cost = cost / 10.0**scale
    is_ref = rows.index.isin(list(err.references))
    ok = np.isfinite(cost) & np.isfinite(error)
    front = pareto_front(np.where(is_ref, np.nan, cost), error)  # the reference is no result to beat
    clean = np.ones(len(rows), bool) if quality is None else (quality.reindex(rows.index).fillna("") == "").to_numpy()
    unknown = np.zeros(len(rows), bool) if quality is None else \
        quality.reindex(rows.index).fillna("").str.contains("not recorded").to_numpy()
    for sel, kw in (((ok & ~front & ~is_ref & clean), {"facecolors": "#56B4E9", "label": "run"}),
                    ((ok & ~front & ~is_ref & ~clean & ~unknown), {"facecolors": "none",
                                                                  "label": "run, wall time not clean (hollow)"}),
                    ((ok & ~front & ~is_ref & unknown), {"facecolors": "#cde6f5",
                                                         "label": "run, CPU use not recorded (pale)"})):
        if sel.any():
            ax.scatter(cost[sel], error[sel], marker="o", edgecolors="#56B4E9", s=45, linewidths=1.3, zorder=3, **kw)
    for sel, kw in (((front & clean), {"facecolors": "#D55E00", "label": "Pareto front"}),
                    ((front & ~clean & ~unknown), {"facecolors": "none",
                                                  "label": "Pareto front, wall time not clean (hollow)"}),
                    ((front & unknown), {"facecolors": "#f2c3a6", "label": "Pareto front, CPU use not recorded "
                                                                           "(pale)"})):
        if sel.any():
            ax.scatter(cost[sel], error[sel], marker="*", s=150, edgecolors="#D55E00", linewidths=1.2, zorder=4, **kw)
    order = np.argsort(cost[front])
    ax.plot(cost[front][order], error[front][order], "-", color="#D55E00", lw=1, zorder=2)
    ref = ok & is_ref
    for sel, face, more in ((ref & clean, "#333333", ""), (ref & ~clean & ~unknown, "white", ", wall time not clean"),
                            (ref & unknown, "#bbbbbb", ", CPU use not recorded")):
        if sel.any():
            ax.scatter(cost[sel], error[sel], marker="D", s=55, facecolors=face, edgecolors="#333333",
                       linewidths=1.3, zorder=4, label=f"reference run (error 0 by construction){more}")
    for c in cost[ref]:
        ax.axvline(c, color="#333333", lw=0.8, ls=":", zorder=1)
    no_error = np.isfinite(cost) & ~np.isfinite(error)
    if no_error.any():  # cost known, error not (unstable or no profile): marked on the top edge
        ax.plot(cost[no_error], np.full(no_error.sum(), 0.97), "x", color="#777777", ms=8,
                transform=ax.get_xaxis_transform(), clip_on=False, label="no error value", zorder=3)
        for c, v in zip(cost[no_error], values[no_error]):
            ax.annotate(parameter_text(axis, v), (c, 0.97), xycoords=("data", "axes fraction"),
                        textcoords="offset points", xytext=(5, -10), fontsize=7, color="#777777")
    for (c, e), text in _labels_by_point(cost[ok], error[ok], values[ok], axis).items():
        ax.annotate(text, (c, e), textcoords="offset points", xytext=(5, 4), fontsize=7)
    finite = np.isfinite(cost)
    if finite.sum() > 1 and np.all(cost[finite] > 0) and cost[finite].max() > 10 * cost[finite].min():
        ax.set_xscale("log")  # costs spanning a decade or more (Δp0 sweeps: cost ~ Δp0^-4)
        ax.xaxis.set_minor_formatter(NullFormatter())
    ax.margins(x=0.15, y=0.12)
    ax.grid(alpha=0.3)
    if not ok.any():
        ax.text(0.5, 0.5, "no run with both cost and error", ha="center", va="center", transform=ax.transAxes)
    return [rid for rid, good in zip(rows.index, ok) if not good], scale


def _superscript(n: int) -> str:
    return str(n).translate(str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹"))


def _thousands(values: np.ndarray) -> int:
    """The power of 1000 (as a power of ten) that brings the largest finite value below 1000."""
    finite = values[np.isfinite(values)]
    if finite.size == 0 or finite.max() < 1000:
        return 0
    return 3 * int(math.floor(math.log10(finite.max()) / 3))


def cost_accuracy_figure(study: StudyResults, axis: str, err: ErrorMeasure, folder: Path) -> SavedFigure:
    """Two panels of cost vs error for the runs along ``axis``: particle-steps (the cost that
    compares across machines), then wall time with the runs whose wall time is not clean hollow."""
    rows = one_at_a_time(study, axis)
    error = err.values.reindex(rows.index).to_numpy(float)
    quality = wall_time_quality(study, rows.index)
    fig, axes = new_figure(10.0, 4.6, ncols=2, sharey=True)
    missing = []
    for ax, (cost_key, xlabel) in zip(axes, PANELS):
        lost, scale = _panel(ax, rows, axis, cost_key, error, err, quality if cost_key == "wall_time_s" else None)
        missing += lost
        ax.set_xlabel(xlabel.replace("[-]", f"[10{_superscript(scale)}]") if scale else xlabel)
    axes[0].set_ylabel(err.label)
    handles, labels = {}, []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in handles:
                handles[lab] = h
                labels.append(lab)
    fig.legend(list(handles.values()), labels, loc="outside lower center", ncols=min(2, len(labels)), fontsize=8)
    fig.suptitle(f"{study.name}: cost vs error along {parameter_text(axis, 0).split(' = ')[0]}", fontsize=10)
    caption = (f"{study.name}: speed vs accuracy along {axis} (one point per run, Pareto front starred). Left: "
               "cost in particle-steps, which compares across machines; right: wall time on the machine that ran "
               f"them. {err.description}")
    if err.references & set(rows.index):
        caption += (f" Diamond and dotted line: the reference, {err.reference_words}, whose error is 0 by "
                    "construction; it is not a result and not on the Pareto front.")
    unclean = {rid: why for rid, why in quality.items() if why and "not recorded" not in why}
    if unclean:
        caption += (" Hollow in the wall-time panel: wall time not a clean measure ("
                    + "; ".join(f"{parameter_text(axis, rows.at[rid, axis])}: {why}" for rid, why in unclean.items())
                    + ").")
    unknown = [rid for rid, why in quality.items() if "not recorded" in why]
    if unknown:
        caption += (" Pale: the run file does not record its CPU time, so whether its wall time was shared with "
                    "other work cannot be told (" + ", ".join(parameter_text(axis, rows.at[rid, axis])
                                                              for rid in unknown) + ").")
    if missing:
        caption += (f" Without an error value (× on the top edge where the cost is known): "
                    f"{', '.join(sorted(set(missing)))}; the table gives the reasons.")
    stem = f"{slug(study.name)}_cost_vs_error_{axis.split('.')[-1]}"
    return save_figure(fig, folder, stem, caption)


def cost_accuracy_table(study: StudyResults, axis: str, err: ErrorMeasure) -> Table:
    rows = one_at_a_time(study, axis)
    error = err.values.reindex(rows.index).to_numpy(float)
    is_ref = rows.index.isin(list(err.references))
    front_t = pareto_front(np.where(is_ref, np.nan, rows["wall_time_s"].to_numpy(float)), error)
    front_p = pareto_front(np.where(is_ref, np.nan, rows["particle_steps"].to_numpy(float)), error)
    quality = wall_time_quality(study, rows.index)
    out = []
    for i, (rid, row) in enumerate(rows.iterrows()):
        pareto = ("reference", "reference") if is_ref[i] else \
            ("yes" if front_p[i] else "no", "yes" if front_t[i] else "no")
        out.append({"value": parameter_text(axis, row[axis]), "particle_steps": row["particle_steps"],
                    "wall_time_s": row["wall_time_s"], "wall_clean": quality.get(rid, "") or "yes",
                    "error": error[i], "pareto_steps": pareto[0], "pareto_time": pareto[1],
                    "why": err.reasons.get(rid, "") if not np.isfinite(error[i]) else "", "run_id": rid})
    columns = [Column("value", axis, latex="", fmt=""), Column("particle_steps", "particle-steps", fmt=".3g"),
               Column("wall_time_s", "wall time [s]", fmt=".1f"),
               Column("wall_clean", "wall time clean?"), Column("error", err.label, fmt=".2f"),
               Column("pareto_steps", "Pareto (particle-steps)"), Column("pareto_time", "Pareto (wall time)")]
    if any(r["why"] for r in out):
        columns.append(Column("why", "why no error value", empty=""))
    columns.append(Column("run_id", "run_id", "run\\_id"))
    notes = []
    if is_ref.any():
        notes.append(f"reference: {err.reference_words}, the run CV(RMSE) is measured against (0 by construction); "
                     "it is not on the Pareto front.")
    notes.append(f"wall time clean?: yes when the run neither resumed from a checkpoint nor had less CPU time than "
                 f"{CLEAN_CPU_SHARE:.0%} of wall time x numba threads (run-file attributes resumed_at_s, cpu_time_s, "
                 "numba_threads); 'not recorded' for files written before cpu_time_s.")
    return Table(name=f"{slug(study.name)}_cost_vs_error_{axis.split('.')[-1]}",
                 caption=f"{study.name}: cost and error along {axis}. {err.description}", columns=columns,
                 rows=out, notes=notes)


__all__ = ["pareto_front", "numerics_axes", "ErrorMeasure", "error_measure", "wall_time_quality",
           "cost_accuracy_figure", "cost_accuracy_table", "CLEAN_CPU_SHARE"]
