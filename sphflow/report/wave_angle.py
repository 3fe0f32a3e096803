"""The wave angles beta_crown and beta_invert: how they depend on their rule's thresholds, and
the cross-sections that are their evidence (the reference paper's Fig. 7).

Both angles are recomputed from each run file's time series over its averaging window
(sphflow.diagnostics.wave_angle.beta_sensitivity), so that a reader sees whether an angle is
a property of the flow or of a chosen threshold. The cross-section pictures draw the
particles that the run file keeps from its last state at the gauge and at the two angles'
sections.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from ..diagnostics.classify import HELICAL
from ..diagnostics.wave_angle import CLOSED_GAP_DP, CROWN_REACH_DP, SHARE, beta_sensitivity
from .figures import MEASURED_BETA_DEG, SavedFigure, new_figure, save_figure
from .tables import Column, Table


def _window(ds: xr.Dataset) -> slice | None:
    evidence = json.loads(ds.attrs.get("classification_evidence", "{}") or "{}")
    samples = evidence.get("window_samples")
    if not samples or not evidence.get("steady", False):
        return None
    return slice(int(samples[0]), int(samples[1]))


def _records_dry_arc(ds: xr.Dataset) -> bool:
    """Whether a run file holds the wall's dry arc (files written before it was measured do not)."""
    return "dry_arc_dp" in ds and bool(np.isfinite(ds["dry_arc_dp"].values).any())


def _span(rows: list[dict], key: str, vary: str) -> str:
    """'a-b' over the rows that vary ``vary`` with the other thresholds at the rule."""
    rule = {"share": SHARE, "crown_reach_dp": CROWN_REACH_DP, "closed_gap_dp": CLOSED_GAP_DP}
    values = [r[key] for r in rows if all(r[k] == v for k, v in rule.items() if k != vary)]
    finite = sorted(v for v in values if math.isfinite(v))
    if not finite:
        return "–"
    text = f"{finite[0]:g}" if finite[0] == finite[-1] else f"{finite[0]:g}–{finite[-1]:g}"
    return text + (" (and none)" if len(finite) < len(values) else "")


def threshold_rows(ds: xr.Dataset, diameter: float, dp: float) -> list[dict] | None:
    """beta_sensitivity of one run file over its steady window (None without one)."""
    window = _window(ds)
    if window is None or "surface_elevation" not in ds:
        return None
    arcs = ds["dry_arc_dp"].values[window] if _records_dry_arc(ds) else None
    return beta_sensitivity(surface_elevation=ds["surface_elevation"].values[window], dry_arc_dp=arcs,
                            theta_deg=ds["theta"].values, section_kind=ds["section_kind"].values.astype(str),
                            diameter=diameter, dp=dp)


def rule_beta_crown(ds: xr.Dataset, diameter: float, dp: float) -> float:
    """beta_crown under today's rule, recomputed from a run file's stored elevations over its
    steady window (NaN without one): for files written before they stored beta_crown."""
    rows = threshold_rows(ds, diameter, dp)
    if not rows:
        return math.nan
    return float(next(r for r in rows if r["rule"])["beta_crown_deg"])


def study_angles(study) -> pd.DataFrame:
    """Per run of a :class:`~sphflow.report.collect.StudyResults`: ``beta_crown`` and ``beta_invert`` [°]
    as stored, with ``beta_crown`` recomputed (:func:`rule_beta_crown`) for a helical run whose
    file predates it; ``crown_recomputed`` says where. beta_invert is never recomputed: it needs
    the wall's dry arc, which older files do not hold."""
    table = study.table
    out = pd.DataFrame({"beta_crown": pd.to_numeric(table.get("beta_crown"), errors="coerce"),
                        "beta_invert": pd.to_numeric(table.get("beta_invert"), errors="coerce"),
                        "crown_recomputed": False}, index=table.index)
    for rid in table.index:
        ds = study.datasets.get(rid)
        if ds is None or math.isfinite(out.at[rid, "beta_crown"]) or table.at[rid, "flow_class"] != HELICAL:
            continue
        row = table.loc[rid]
        D, dp = float(row.get("scene.diameter", math.nan)), float(row.get("numerics.dp", math.nan))
        if math.isfinite(D) and math.isfinite(dp) and "theta" in ds:
            value = rule_beta_crown(ds, D, dp)
            if math.isfinite(value):
                out.at[rid, "beta_crown"], out.at[rid, "crown_recomputed"] = value, True
    return out


def threshold_table(name: str, runs: list[tuple[str, str, xr.Dataset, float, float]]) -> Table:
    """One row per run: both angles under the rule and their range as each threshold varies.

    ``runs`` holds (run_id, label, dataset, D, dp).
    """
    rows, old = [], []
    for rid, label, ds, diameter, dp in runs:
        sens = threshold_rows(ds, diameter, dp)
        if sens is None:
            continue
        rule = next(r for r in sens if r["rule"])
        recorded = _records_dry_arc(ds)
        if not recorded:
            old.append(rid)
        rows.append({"run": label, "run_id": rid,
                     "crown": rule["beta_crown_deg"], "crown_share": _span(sens, "beta_crown_deg", "share"),
                     "crown_reach": _span(sens, "beta_crown_deg", "crown_reach_dp"),
                     "invert": rule["beta_invert_deg"] if recorded else math.nan,
                     "invert_share": _span(sens, "beta_invert_deg", "share") if recorded else "not recorded",
                     "invert_gap": _span(sens, "beta_invert_deg", "closed_gap_dp") if recorded else "not recorded"})
    notes = [f"The rule: β_crown where the outer-wall elevation is at least D − {CROWN_REACH_DP:g} Δp0, β_invert at "
             f"or after it where the wall's largest dry arc is at most {CLOSED_GAP_DP:g} Δp0, each in at least "
             f"{SHARE:.0%} of the steady window's samples. The columns 'over' give the range of the angle when one "
             f"threshold varies (share 30-70%, crown reach 1-2 Δp0, closing gap 1.5-3 Δp0) and the others stay at "
             f"the rule; 'none' means some setting finds no such section. The experiment's β = "
             f"{MEASURED_BETA_DEG:g}° is where the wave reached the invert."]
    if old:
        notes.append(f"β_invert not recorded for {len(old)} run(s) written before the wall's dry arc was measured "
                     f"({', '.join(old)}); their β_crown is recomputed with today's rule from the stored elevations.")
    return Table(name=f"{name}_beta_thresholds",
                 caption=f"{name}: the wave angles and how they move with their rule's thresholds.",
                 columns=[Column("run", "run"), Column("crown", "β_crown [°]", fmt=".1f"),
                          Column("crown_share", "β_crown over share"), Column("crown_reach", "β_crown over reach"),
                          Column("invert", "β_invert [°]", fmt=".1f"),
                          Column("invert_share", "β_invert over share"), Column("invert_gap", "β_invert over gap"),
                          Column("run_id", "run_id")],
                 rows=rows, notes=notes)


def dry_arc_table(name: str, runs: list[tuple[str, str, xr.Dataset, float, float]]) -> Table:
    """The wall's largest dry arc in millimetres at each bend section, one column per run.

    The median over each run's steady window of ``dry_arc_dp`` times its dp: in metres rather
    than in particles, so that runs at several spacings can be set side by side. Where the
    arcs agree from one dp to the next, the open perimeter is a property of the flow, not of
    the resolution. ``runs`` holds (run_id, label, dataset, D, dp); runs without a steady window
    or a recorded dry arc are left out.
    """
    columns, rows, by_theta = [Column("theta", "θ [°]", fmt="g")], [], {}
    for k, (rid, label, ds, _diameter, dp) in enumerate(runs):
        window = _window(ds)
        if window is None or not _records_dry_arc(ds):
            continue
        with warnings.catch_warnings():  # a section without any sample in the window stays NaN (a dash)
            warnings.simplefilter("ignore", RuntimeWarning)
            arcs_mm = np.nanmedian(ds["dry_arc_dp"].values[window], axis=0) * dp * 1000.0
        bend = ds["section_kind"].values.astype(str) == "bend"
        for theta, arc in zip(ds["theta"].values[bend], arcs_mm[bend]):
            by_theta.setdefault(round(float(theta), 6), {})[f"run{k}"] = float(arc)
        columns.append(Column(f"run{k}", f"{label} ({rid}) [mm]", fmt=".0f"))
    for theta in sorted(by_theta):
        rows.append({"theta": theta, **by_theta[theta]})
    notes = [f"The median over each run's steady window of the largest arc of the wall band that holds no fluid "
             f"particle, in mm. The perimeter counts as closed (β_invert) where this arc is at most "
             f"{CLOSED_GAP_DP:g} Δp0 in at least {SHARE:.0%} of the samples."]
    return Table(name=f"{name}_dry_arc", caption=f"{name}: the wall's largest dry arc along the bend [mm].",
                 columns=columns, rows=rows, notes=notes)


def _section_of(ds: xr.Dataset, theta: float) -> int | None:
    if not math.isfinite(theta):
        return None
    hits = np.flatnonzero(np.isclose(ds["theta"].values, theta))
    return int(hits[0]) if len(hits) else None


def cross_section_figure(ds: xr.Dataset, diameter: float, dp: float, folder: Path, stem: str, title: str
                         ) -> SavedFigure | None:
    """The gauge, beta_crown and beta_invert sections of one run at its end (None without a snapshot)."""
    if "snapshot_section" not in ds or ds["snapshot_section"].size == 0:
        return None
    kinds = ds["section_kind"].values.astype(str)
    panels = [("gauge", int(np.flatnonzero(kinds == "gauge")[0]) if (kinds == "gauge").any() else None)]
    for key, what in (("beta_crown", "β_crown"), ("beta_invert", "β_invert")):
        theta = float(ds[key]) if key in ds else math.nan
        panels.append((f"{what} = {theta:g}°" if math.isfinite(theta) else f"{what}: none", _section_of(ds, theta)))
    if "beta_invert" in ds and not math.isfinite(float(ds["beta_invert"])) and (kinds == "bend").any():
        last = int(np.flatnonzero(kinds == "bend")[-1])  # where the wave has had the whole bend to close
        panels.append((f"bend end, θ = {float(ds['theta'].values[last]):g}°: β_invert not reached", last))
    panels = [(label, k) for label, k in panels if k is not None]
    if not panels:
        return None
    section = ds["snapshot_section"].values
    fig, axes = new_figure(3.3 * len(panels), 3.6, ncols=len(panels), squeeze=False)
    ring = np.linspace(0.0, 2.0 * math.pi, 200)
    for ax, (label, k) in zip(axes.flat, panels):
        here = section == k
        points = ax.scatter(ds["snapshot_eta"].values[here], ds["snapshot_zeta"].values[here],
                            c=ds["snapshot_u"].values[here], s=max(3.0, 30.0 * (dp / 0.01) ** 2), cmap="viridis",
                            vmin=0.0, vmax=float(np.nanmax(ds["snapshot_u"].values)) if here.any() else 1.0)
        ax.plot(0.5 * diameter * np.sin(ring), 0.5 * diameter * (1 - np.cos(ring)), "k-", lw=0.8)
        ax.set_aspect("equal")
        ax.set_title(f"{label} (section {k})", fontsize=8)
        ax.set_xlabel("η, towards the bend centre [m]")
    axes.flat[0].set_ylabel("ζ above the invert [m]")
    fig.colorbar(points, ax=axes.ravel().tolist(), label="u along the centreline [m/s]", shrink=0.8)
    fig.suptitle(title, fontsize=9)
    caption = (f"{title}: fluid particles within ±Δp0 of the gauge section and of the β_crown and β_invert "
               f"sections at the end of the run (η > 0 is the inner side; where β_invert is not reached, the bend's "
               f"last section). At β_invert the water that climbed the outer wall and crossed the crown has come "
               f"down the inner side: the wall is wetted all round.")
    return save_figure(fig, folder, stem, caption)


__all__ = ["threshold_rows", "threshold_table", "dry_arc_table", "cross_section_figure", "rule_beta_crown", "study_angles"]
