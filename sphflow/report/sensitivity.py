"""Sensitivity to artificial viscosity α and particle spacing Δp0 (the reference paper's Tables 1-2,
Figs 9-12).

The reference paper varies one parameter at a time around the calibrated setting (α = 0,
Δp0 = 4.5 mm). A study may sweep either or both; for each swept axis the runs used are those
whose other swept parameters sit at their base value (the study's base configuration when
that value was run, else the most common value), so that a full α × Δp0 grid reduces to the
paper's two one-at-a-time tables.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from ..diagnostics.classify import class_name
from ..diagnostics.loss import XI_GAINED_HEAD, XI_T95, XI_UNRESOLVED, bend_loss_verdict
from .accuracy import Accuracy
from .collect import StudyResults
from .figures import MEASURED_BETA_DEG, SavedFigure, is_calibration_case, new_figure, save_figure, slug
from .tables import Column, Table
from .wave_angle import study_angles

BETA_DEFINITION = ("β_invert (the reference paper's β, measured 22.5° in its calibration experiment): the first "
                   "bend section where the wave that crossed the crown has come down the inner side, so that the "
                   "wall is wetted all round; β_crown: the first bend section where the outer-wall wave reaches "
                   "the crown (rules: docs/run_file_schema.md).")
RECOMPUTED_NOTE = ("β_crown marked * is recomputed with today's rule from the run file's stored elevations: the file "
                   "was written before run files stored β_crown (and it holds no dry-arc series, so β_invert cannot "
                   "be recomputed).")

AXES = {
    "numerics.alpha": {"symbol": "α", "label": "artificial viscosity α [-]", "scale": 1.0, "unit": "",
                       "stem": "alpha", "latex": r"$\alpha$"},
    "numerics.dp": {"symbol": "Δp0", "label": "initial particle spacing Δp0 [mm]", "scale": 1000.0,
                    "unit": " mm", "stem": "dp", "latex": r"$\Delta p_0$ [mm]"},
}


def sensitivity_axes(study: StudyResults) -> list[str]:
    """The reference paper's sensitivity axes that this study sweeps."""
    return [axis for axis in AXES if axis in study.swept]


def base_value(study: StudyResults, param: str):
    """The value of ``param`` the other axes are held at (see the module docstring)."""
    values = study.table[param].dropna() if param in study.table else pd.Series(dtype=float)
    if values.empty:
        return math.nan
    base = study.base.get(param)
    if base is not None and same_value(values, base).any():
        return values[same_value(values, base)].iloc[0]
    return values.mode().iloc[0]


def same_value(series: pd.Series, value) -> pd.Series:
    """Element-wise equality, to 1e-9 relative for numbers (values pass through JSON and netCDF)."""
    try:
        return pd.Series(np.isclose(series.astype(float), float(value), rtol=1e-9, atol=0.0), index=series.index)
    except (TypeError, ValueError):
        return series.astype(str) == str(value)


def one_at_a_time(study: StudyResults, axis: str) -> pd.DataFrame:
    """Rows of ``study`` varying only ``axis`` (others at base), sorted by ``axis``."""
    table = study.table
    mask = pd.Series(True, index=table.index)
    for other in study.swept:
        if other != axis and other in table:
            mask &= same_value(table[other], base_value(study, other))
    return table[mask & table[axis].notna()].sort_values(axis, kind="stable")


#: Readable names of other parameters a study may hold fixed while one axis varies.
OTHER_LABELS = {"numerics.shepard_every": ("Shepard every", " steps"), "numerics.courant": ("Courant", ""),
                "fluid.sound_speed": ("c0", " m/s"), "scene.buffer_offset_dp": ("δz/Δp0", ""),
                "scene.h0_over_D": ("h0/D", ""), "scene.froude": ("Fr0", ""), "time.t_end": ("t_end", " s")}


def parameter_text(param: str, value) -> str:
    """'α = 0.01', 'Δp0 = 4.5 mm', 'Shepard every = 35 steps', or 'param = value'."""
    if param in AXES:
        spec = AXES[param]
        return f"{spec['symbol']} = {float(value) * spec['scale']:g}{spec['unit']}"
    name, unit = OTHER_LABELS.get(param, (param, ""))
    text = f"{value:g}" if isinstance(value, (int, float, np.number)) else str(value)
    return f"{name} = {text}{unit}"


def _fixed_text(study: StudyResults, axis: str) -> str:
    return ", ".join(parameter_text(other, base_value(study, other)) for other in study.swept if other != axis)


XI_INTERVAL_NOTE = ("ξ ±: the half-width of ξ's 95% confidence interval, from its batch-means standard error over "
                    "the steady window (4 batches, Student's t); – where the run file predates it or there is no ξ.")


def _xi_std_error(row) -> float:
    """The run's xi_std_error; NaN for a study table of files that predate it."""
    return float(row.get("xi_std_error", math.nan))


def sensitivity_table(study: StudyResults, axis: str, acc: Accuracy) -> Table:
    """CV(RMSE) [%], β_invert, β_crown and ξ per value of ``axis`` (the reference paper's Table 1 for α,
    Table 2 for Δp0)."""
    spec = AXES[axis]
    key = spec["stem"] + ("_mm" if spec["unit"] else "")  # CSV column: alpha or dp_mm
    angles = study_angles(study)
    rows = []
    for rid, row in one_at_a_time(study, axis).iterrows():
        cv = acc.cv.get(rid, math.nan)
        crown = angles.at[rid, "beta_crown"]
        xi_se = _xi_std_error(row)
        rows.append({
            key: row[axis] * spec["scale"], "cv_rmse_percent": 100 * cv if np.isfinite(cv) else math.nan,
            "cv_source": acc.source.get(rid, "") or acc.reason.get(rid, ""),
            "beta_invert_deg": angles.at[rid, "beta_invert"],
            "beta_crown_deg": f"{crown:.1f}*" if angles.at[rid, "crown_recomputed"] else crown,
            "xi": row["xi"], "xi_ci95": XI_T95 * xi_se, "xi_verdict": bend_loss_verdict(row["xi"], xi_se),
            "flow_class": class_name(row["flow_class"]),
            "run_id": rid,
        })
    paper_table = "Table 1" if axis == "numerics.alpha" else "Table 2"
    fixed = _fixed_text(study, axis)
    caption = (f"{study.name}: CV(RMSE) of the inner-wall surface elevation over the bend sections per "
               f"{spec['symbol']}{' (' + fixed + ')' if fixed else ''}, as the reference paper's {paper_table}. "
               f"{acc.caption()}")
    columns = [
        Column(key, f"{spec['symbol']}{' [mm]' if spec['unit'] else ''}", spec["latex"], "g"),
        Column("cv_rmse_percent", "CV(RMSE) [%]", r"CV(RMSE) [\%]", ".1f"),
        Column("beta_invert_deg", "β_invert [°]", r"$\beta_\mathrm{invert}$ [$^\circ$]", ".1f"),
        Column("beta_crown_deg", "β_crown [°]", r"$\beta_\mathrm{crown}$ [$^\circ$]", _angle),
        Column("xi", "ξ [-]", r"$\xi$ [-]", ".3f"),
        Column("xi_ci95", "ξ ± (95%) [-]", r"$\xi$ $\pm$ (95\%) [-]", ".3f"),
        Column("flow_class", "flow class", "flow class"),
        Column("cv_source", "CV(RMSE) source / why missing", "CV(RMSE) source", empty=""),
        Column("run_id", "run_id", "run\\_id"),
    ]
    notes = ["CV(RMSE) = sqrt(Σ (z_i − z_ref,i)² / n) / (Σ z_ref,i / n) over the n bend sections (the reference "
             "paper's Eq. 13, n = 8 there).", BETA_DEFINITION]
    if angles["crown_recomputed"].reindex([r["run_id"] for r in rows]).any():
        notes.append(RECOMPUTED_NOTE)
    if any(not np.isfinite(r["beta_invert_deg"]) for r in rows):
        notes.append("β – : not reached in that run, or (β_invert) not recorded: files written before 2026-12-17 "
                     "hold no dry-arc series.")
    if any(not np.isfinite(r["xi"]) for r in rows):
        notes.append("ξ – : no bend loss coefficient stored (no steady window, or the run was unstable).")
    if any(np.isfinite(r["xi_ci95"]) for r in rows):
        notes.append(XI_INTERVAL_NOTE)
    unresolved = [r["run_id"] for r in rows if r["xi_verdict"] == XI_UNRESOLVED]
    gained = [r["run_id"] for r in rows if r["xi_verdict"] == XI_GAINED_HEAD]
    if unresolved:
        notes.append(f"ξ not resolved (run {', '.join(unresolved)}): its 95% interval holds 0, so that run cannot "
                     f"tell its bend loss from none.")
    if gained:
        notes.append(f"ξ < 0 (run {', '.join(gained)}): the flow gained head through the bend, which no bend does; "
                     f"that run's energy balance is a numerical error, whatever its flow class.")
    return Table(name=f"{slug(study.name)}_cv_rmse_vs_{spec['stem']}", caption=caption, columns=columns,
                 rows=rows, notes=notes)


def _angle(value) -> str:
    return value if isinstance(value, str) else format(value, ".1f")


def _calibration(study: StudyResults, rows: pd.DataFrame) -> bool:
    h = rows["scene.h0_over_D"] if "scene.h0_over_D" in rows else pd.Series(dtype=float)
    f = rows["scene.froude"] if "scene.froude" in rows else pd.Series(dtype=float)
    return len(h) > 0 and all(is_calibration_case(a, b) for a, b in zip(h, f))


def sensitivity_figure(study: StudyResults, axis: str, quantity: str, folder: Path) -> SavedFigure:
    """β or ξ against α or Δp0 (the reference paper's Figs 9-12); β figures draw β_invert and
    β_crown, with the measured 22.5° line when the runs are the paper's calibration case
    (h0/D = 0.6, Fr0 = 2.28)."""
    spec = AXES[axis]
    rows = one_at_a_time(study, axis)
    x = rows[axis].to_numpy(float) * spec["scale"]
    angles = study_angles(study).reindex(rows.index)
    if quantity == "beta":
        y = angles["beta_invert"].to_numpy(float)
    else:
        y = rows[quantity].to_numpy(float) if quantity in rows else np.full(len(rows), np.nan)
    fig, ax = new_figure(5.6, 4.2)
    ok = np.isfinite(y)
    if ok.any():
        ax.plot(x[ok], y[ok], "o-", color="#0072B2",
                label="SPH β_invert (wave reaches the invert)" if quantity == "beta" else "SPH")
    bars = np.zeros(len(rows), bool)
    if quantity == "xi" and "xi_std_error" in rows:
        half = XI_T95 * rows["xi_std_error"].to_numpy(float)
        bars = ok & np.isfinite(half)
        if bars.any():
            ax.errorbar(x[bars], y[bars], yerr=half[bars], fmt="none", ecolor="#0072B2", capsize=3,
                        label="95% confidence interval")
            ax.axhline(0.0, color="#777777", lw=0.8)
    crown_ok = np.zeros(len(rows), bool)
    recomputed = angles["crown_recomputed"].to_numpy(bool)
    if quantity == "beta":
        crown = angles["beta_crown"].to_numpy(float)
        crown_ok = np.isfinite(crown)
        if crown_ok.any():
            ax.plot(x[crown_ok], crown[crown_ok], "s--", mfc="none", color="#56B4E9",
                    label="SPH β_crown (wave reaches the crown)" + (" *" if recomputed.any() else ""))
    lost = ~ok & ~crown_ok if quantity == "beta" else ~ok
    if lost.any():  # runs without a value: open markers on the top edge, so the sweep stays visible
        ax.plot(x[lost], np.full(lost.sum(), 0.97), "v", mfc="none", color="#777777", ms=8,
                transform=ax.get_xaxis_transform(), clip_on=False,
                label="no wave angle" if quantity == "beta" else "no value stored")
    ax.margins(x=0.08, y=0.15)
    name = {"beta": "wave angle from the bend start [°]", "xi": "bend loss coefficient ξ [-]"}[quantity]
    paper_fig = {("numerics.alpha", "beta"): 9, ("numerics.dp", "beta"): 10, ("numerics.alpha", "xi"): 11,
                 ("numerics.dp", "xi"): 12}[(axis, quantity)]
    what = "wave angles β_invert and β_crown" if quantity == "beta" else name.split(" [")[0]
    caption = f"{study.name}: {what} vs {spec['symbol']} (as the reference paper's Fig. {paper_fig})."
    if quantity == "beta":
        caption += " " + BETA_DEFINITION
        if _calibration(study, rows):
            ax.axhline(MEASURED_BETA_DEG, color="#D55E00", ls="--",
                       label=f"measured β = {MEASURED_BETA_DEG:g}° (wave reaches the invert)")
            caption += (f" Dashed: the measured β = {MEASURED_BETA_DEG:g}° of the calibration experiment (the "
                        "reference paper's Fig. 7); compare it with β_invert.")
        else:
            caption += " No measured β is drawn: these runs are not the reference paper's calibration case."
        if recomputed[crown_ok].any():
            caption += " " + RECOMPUTED_NOTE
        no_invert = [f"{v:g}" for v, good in zip(x, ok) if not good]
        if no_invert:
            caption += (f" No β_invert at {spec['symbol']} = {', '.join(no_invert)}: not reached, or not recorded "
                        "(files written before 2026-12-17 hold no dry-arc series).")
    if bars.any():
        caption += (" Bars: ξ's 95% confidence intervals (batch means over the steady window, 4 batches, Student's "
                    "t); a bar that crosses 0 is a loss the run did not resolve.")
    missing = [f"{v:g}" for v, gone in zip(x, lost) if gone]
    if missing:
        caption += f" No value (▽ on the top edge): {spec['symbol']} = {', '.join(missing)}."
    if not (ok | crown_ok).any():
        ax.text(0.5, 0.5, "no finite values", ha="center", va="center", transform=ax.transAxes)
    fixed = _fixed_text(study, axis)
    ax.set_title(f"{study.name}{' (' + fixed + ')' if fixed else ''}", fontsize=9)
    ax.set_xlabel(spec["label"])
    ax.set_ylabel(name)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncols=1, frameon=False)
    stem = f"{slug(study.name)}_{quantity}_vs_{spec['stem']}"
    return save_figure(fig, folder, stem, caption)


__all__ = ["AXES", "sensitivity_axes", "base_value", "one_at_a_time", "sensitivity_table", "sensitivity_figure",
           "parameter_text"]
