"""Helical-onset map (the reference paper's Fig. 14): flow type of every run over (h0/D, Fr0), with
limit curves and the paper's experiment.

One marker per run, shape and colour by flow class. The **SPH onset boundary** is derived
from the runs alone: for each h0/D the runs were asked for (their nominal value, to 1e-6) it
is the midpoint between the highest Fr0 classed ``no_turning`` and the lowest Fr0 classed
``helical``. Where every such run at an h0/D is helical, the onset lies below the lowest of
them: an **upper bound**, drawn as a bar with a downward arrow and given as "< Fr0" in the
table (the onset search stops that way when the flow is helical already at its
``froude_min``); where none is, a lower bound (upward arrow, "> Fr0"). If the highest
no-turning Fr0 lies above the lowest helical one the classes overlap at that h0/D; the
midpoint is still given and the table flags it.

Choking and unstable runs do not enter the boundary, nor do runs that could not establish
their class (inconclusive) or whose achieved gauge depth missed h0 by more than the gauge
tolerance: each run is drawn where its inflow really was (the achieved h0/D and Fr0, from the
steady-window gauge depth and discharge; the nominal values for a run without a steady
mean), and the runs that do not enter the boundary are drawn hollow, each kind named in the
legend. When the runs use several numerics settings (α, Δp0), the boundary comes from the
most common one only (the others are drawn hollow too), so that two resolutions are never
blended into one curve.

The reference paper's experiment (h0/D = 0.6, Fr0 = 2.28: helical, β = 22.5°) is drawn as a
measurement on every map whose runs are in its bend (D = 0.15 m, R/D = 3, Θ = 45°).

Limit curves come from ``sphflow/data/curves/*.toml`` (:mod:`sphflow.report.limit_curves`). A curve
whose data is not filled in is no legend entry: the caption names it, with its citation.
The Knapp-Ippen screening curve is evaluated for every distinct bend geometry (D, R, Θ)
among the runs. The legend sits below the axes, so the map keeps the figure's width.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.lines import Line2D
from matplotlib.path import Path as MplPath

from ..diagnostics.classify import CONCLUSIVE_NAMES, FLOW_CLASSES, HELICAL, INCONCLUSIVE, NO_TURNING
from ..hydraulics import measured_froude_number
from .limit_curves import BendGeometry, LimitCurve
from .figures import CLASS_STYLE, EXPERIMENT, new_figure, save_figure
from .tables import Column, Table

#: The classes that bound the onset: the highest no_turning and the lowest helical Fr0.
BOUNDING_NAMES = (FLOW_CLASSES[NO_TURNING], FLOW_CLASSES[HELICAL])
CURVE_COLORS = ("#009E73", "#56B4E9", "#E69F00", "#F0E442", "#882255")


def achieved_inflow(runs: pd.DataFrame) -> pd.DataFrame:
    """Columns ``h0_over_D_nominal``, ``fr0_nominal``, ``gauge_met`` (bool) and ``conclusive``
    added, and ``h0_over_D`` and ``fr0`` moved to the achieved inflow where the run measured it.

    Run files written before they stored the achieved inflow give it through their
    ``gauge_depth_mean`` and ``discharge_mean`` and their parameters (D, g, gauge tolerance).
    """
    out = runs.copy()
    out["h0_over_D_nominal"], out["fr0_nominal"] = out["h0_over_D"], out["fr0"]
    column = lambda name, default=np.nan: (pd.to_numeric(out[name], errors="coerce") if name in out
                                           else pd.Series(default, index=out.index, dtype=float))
    diameter = column("scene.diameter")
    gravity = column("fluid.gravity", 9.81).fillna(9.81)
    depth, discharge = column("gauge_depth_mean"), column("discharge_mean")
    h_ach = column("h0_over_D_achieved").fillna(depth / diameter)
    fr_ach = column("froude_achieved").fillna(pd.Series(
        measured_froude_number(discharge.to_numpy(), depth.to_numpy(), diameter.to_numpy(), gravity.to_numpy()),
        index=out.index))
    tolerance = column("scene.gauge_tolerance", 0.02).fillna(0.02)
    met = column("gauge_met")
    derived = (np.abs(h_ach / out["h0_over_D_nominal"] - 1.0) <= tolerance).astype(float).where(np.isfinite(h_ach))
    met = met.fillna(derived)
    out["gauge_known"] = np.isfinite(met)
    out["gauge_met"] = met == 1.0  # a run with no steady gauge depth has not shown that it met it
    has = np.isfinite(h_ach) & np.isfinite(fr_ach)
    out.loc[has, "h0_over_D"] = h_ach[has]
    out.loc[has, "fr0"] = fr_ach[has]
    out["conclusive"] = out["flow_class_name"].isin(CONCLUSIVE_NAMES)
    return out


def usable_for_boundary(runs: pd.DataFrame) -> pd.Series:
    """Runs that may bound the onset: conclusive and at the gauge depth they were asked for."""
    met = runs["gauge_met"] if "gauge_met" in runs else pd.Series(True, index=runs.index)
    return runs["flow_class_name"].isin(BOUNDING_NAMES) & met.astype(bool)


def onset_boundary(h0_over_D, fr0, classes, bounds: bool = False) -> pd.DataFrame:
    """Per h0/D: highest no-turning Fr0, lowest helical Fr0, their midpoint and an overlap flag.

    Only h0/D values with at least one run of each of the two classes appear, unless
    ``bounds``: then an h0/D whose runs are all helical gives an upper bound (the onset lies
    below its lowest helical Fr0: the flow was helical already there), and one whose runs
    are all no-turning a lower bound. Column ``bound`` says which: "midpoint", "upper" or
    "lower"; ``fr0_onset`` is the midpoint, or the bound itself.
    """
    frame = pd.DataFrame({"h0_over_D": np.asarray(h0_over_D, float), "fr0": np.asarray(fr0, float),
                          "cls": list(classes)})
    frame = frame[np.isfinite(frame["h0_over_D"]) & np.isfinite(frame["fr0"])]
    out = []
    for key, group in frame.groupby(frame["h0_over_D"].round(6), sort=True):
        smooth = group.loc[group["cls"] == FLOW_CLASSES[NO_TURNING], "fr0"]
        helical = group.loc[group["cls"] == FLOW_CLASSES[HELICAL], "fr0"]
        lo = float(smooth.max()) if not smooth.empty else np.nan
        hi = float(helical.min()) if not helical.empty else np.nan
        if smooth.empty or helical.empty:
            if bounds and not (smooth.empty and helical.empty):
                out.append({"h0_over_D": float(key), "fr0_no_turning_max": lo, "fr0_helical_min": hi,
                            "fr0_onset": hi if smooth.empty else lo, "overlap": False,
                            "bound": "upper" if smooth.empty else "lower"})
            continue
        out.append({"h0_over_D": float(key), "fr0_no_turning_max": lo, "fr0_helical_min": hi,
                    "fr0_onset": 0.5 * (lo + hi), "overlap": lo > hi, "bound": "midpoint"})
    return pd.DataFrame(out, columns=["h0_over_D", "fr0_no_turning_max", "fr0_helical_min", "fr0_onset",
                                      "overlap", "bound"])


def experiment_on_map(geometries: list[BendGeometry]) -> bool:
    """Whether the reference paper's experiment belongs on a map of runs in these bends
    (D, R and Θ equal to its, to 1e-3 relative)."""
    e = EXPERIMENT
    return any(abs(g.D - e["D"]) <= 1e-3 * e["D"] and abs(g.R - e["R"]) <= 1e-3 * e["R"]
               and abs(g.Theta_deg - e["Theta_deg"]) <= 1e-3 * e["Theta_deg"] for g in geometries)


def experiment_text() -> str:
    e = EXPERIMENT
    return (f"Star: the reference paper's experiment, a measurement, at h0/D = {e['h0_over_D']:.2g}, "
            f"Fr0 = {e['froude']:.3g} (Q = {1000 * e['discharge']:.1f} l/s, h0 = {e['h0']:g} m, D = {e['D']:g} m): "
            f"{e['flow_class']} flow, β = {e['beta_deg']:g}° (the wave reaches the invert).")


def _draw_experiment(ax) -> None:
    e = EXPERIMENT
    ax.scatter([e["h0_over_D"]], [e["froude"]], marker="*", s=260, facecolors="#F0E442", edgecolors="black",
               linewidths=1.0, zorder=6, label=f"measured (reference paper's experiment): {e['flow_class']}, "
                                               f"β = {e['beta_deg']:g}°")


def _arrow_marker(direction: int, centred: bool = False) -> MplPath:
    """A bar at the point with an arrow from it, pointing down (-1) or up (+1): the marker of a
    bound. Matplotlib scales a path marker about its origin, so the bar stays on the value;
    ``centred`` moves the origin to the middle (for the legend, whose rows are centred)."""
    d = float(direction)
    verts = [(-0.35, 0.0), (0.35, 0.0), (0.0, 0.0), (0.0, 0.75 * d), (-0.22, 0.6 * d), (0.0, 1.0 * d),
             (0.22, 0.6 * d), (0.0, 0.75 * d)]
    if centred:
        verts = [(x, y - 0.5 * d) for x, y in verts]
    codes = [MplPath.MOVETO, MplPath.LINETO, MplPath.MOVETO, MplPath.LINETO, MplPath.MOVETO, MplPath.LINETO,
             MplPath.LINETO, MplPath.LINETO]
    return MplPath(verts, codes)


BOUND_STYLE = {
    "upper": {"marker": _arrow_marker(-1), "legend": _arrow_marker(-1, True),
              "label": "SPH onset upper bound (helical at the lowest Fr0 run)"},
    "lower": {"marker": _arrow_marker(+1), "legend": _arrow_marker(+1, True),
              "label": "SPH onset lower bound (no helical run up to the highest Fr0)"},
}


def _draw_curves(ax, curves: list[LimitCurve], geometries: list[BendGeometry], undrawn: list | None = None
                 ) -> list[str]:
    """Draw every curve with data; return one note per curve drawn with caveats, and per curve not
    drawn unless ``undrawn`` is given: curves without data then go there, for the caption, and are
    never legend entries."""
    notes, color = [], iter(CURVE_COLORS * 4)
    for curve in curves:
        if not curve.has_data:
            if undrawn is not None:
                undrawn.append(curve)
            else:
                notes.append(f"{curve.name} ({curve.citation}) is not drawn: its data is not filled in yet "
                             f"({curve.path.name}).")
            continue
        if curve.kind == "screening":
            if not geometries:
                notes.append(f"{curve.name} is not drawn: no run states its bend geometry (D, R, Θ).")
                continue
            for geom in geometries:
                x, y = curve.evaluate(geom)
                label = curve.legend_label() + (f", {geom.label()}" if len(geometries) > 1 else "")
                ax.plot(x, y, ls="--", color="#555555", lw=1.4, label=label)
            notes.append(f"{curve.name}: analytic approximation, not a measurement ({curve.notes})")
            continue
        x, y = curve.evaluate()
        ax.plot(x, y, "-", color=next(color), lw=1.8, label=curve.legend_label())
        if np.isfinite(curve.R_over_D) and geometries and any(
                abs(g.R / g.D - curve.R_over_D) > 1e-3 * curve.R_over_D for g in geometries):
            notes.append(f"{curve.name} was fitted for R/D = {curve.R_over_D:g}; the runs' geometry differs.")
    return notes


def undrawn_curves_text(curves: list[LimitCurve]) -> str:
    """The caption's sentence on the curves without data: who they are and that their
    coefficients are not available ('' when every curve has data)."""
    if not curves:
        return ""
    items = "; ".join(f"{c.name} ({c.citation.rstrip('.')}{', doi:' + c.doi if c.doi else ''})" for c in curves)
    return (f"Not drawn: {items}. Their coefficients (or data points) are not available to the project, "
            "so these curves cannot be drawn.")


def numerics_setting(runs: pd.DataFrame) -> pd.Series:
    """'α = 0, Δp0 = 4.5 mm' per run ('' where the parameters do not say)."""
    def text(a, d):
        try:
            return f"α = {float(a):g}, Δp0 = {1000 * float(d):g} mm" if np.isfinite([a, d]).all() else ""
        except (TypeError, ValueError):
            return ""
    alpha = runs["numerics.alpha"] if "numerics.alpha" in runs else pd.Series(np.nan, index=runs.index)
    dp = runs["numerics.dp"] if "numerics.dp" in runs else pd.Series(np.nan, index=runs.index)
    return pd.Series([text(a, d) for a, d in zip(alpha, dp)], index=runs.index)


def boundary_selection(runs: pd.DataFrame) -> tuple[pd.Series, str]:
    """Which runs the boundary is derived from, and a sentence saying so.

    All runs when they share one numerics setting; otherwise only those at the most common
    (α, Δp0), because a boundary mixing resolutions would blur two answers into one. Between
    settings with as many runs, the finest spacing is taken (then the smallest α).
    """
    setting = numerics_setting(runs)
    kinds = setting[setting != ""].value_counts()
    if len(kinds) <= 1:
        return pd.Series(True, index=runs.index), ""
    dp = pd.to_numeric(runs.get("numerics.dp", pd.Series(np.nan, index=runs.index)), errors="coerce")
    alpha = pd.to_numeric(runs.get("numerics.alpha", pd.Series(np.nan, index=runs.index)), errors="coerce")
    ranked = sorted(kinds.index, key=lambda k: (-int(kinds[k]), float(dp[setting == k].iloc[0]),
                                                float(alpha[setting == k].iloc[0])))
    chosen = ranked[0]
    n = int(kinds[chosen])
    tie = ", the finest of the settings with as many runs" if (kinds == n).sum() > 1 else ""
    return setting == chosen, (f"The runs use {len(kinds)} numerics settings; the SPH boundary uses only the "
                               f"{n} run{'s' if n != 1 else ''} at {chosen}{tie}. Their markers are filled, the "
                               "others' hollow.")


def depth_key(runs: pd.DataFrame) -> pd.Series:
    """The h0/D a run was asked for (its nominal value), which groups the runs of one depth.

    The runs that bound the onset met their gauge depth within the gauge tolerance, so their
    achieved h0/D, where the map draws them, differs from this by at most that tolerance.
    """
    return runs["h0_over_D_nominal"] if "h0_over_D_nominal" in runs else runs["h0_over_D"]


def plot_onset_map(runs: pd.DataFrame, curves: list[LimitCurve], geometries: list[BendGeometry], ax=None,
                   undrawn: list | None = None):
    """Draw the onset map on ``ax`` (a new figure if None); returns (ax, notes).

    ``runs`` needs columns ``h0_over_D``, ``fr0`` and ``flow_class_name`` (and, to tell numerics
    settings apart, ``numerics.alpha`` and ``numerics.dp``). Curves without data are never
    legend entries: they go to ``undrawn`` when given (for the caption), else to the notes.
    The reference paper's experiment is drawn when one of ``geometries`` is its bend.
    """
    if ax is None:
        _, ax = new_figure(8.6, 5.0)
    used, why = boundary_selection(runs)
    for name, style in CLASS_STYLE.items():
        of_class = runs[runs["flow_class_name"] == name]
        for kind, sel in _marker_groups(of_class, used).items():
            if sel.empty:
                continue
            filled = kind == "" and name != "inconclusive"  # a run without an answer is never filled
            label = f"{style['label']} ({len(sel)})" + (f", {kind}" if kind else "")
            ax.scatter(sel["h0_over_D"], sel["fr0"], marker=style["marker"],
                       facecolors=style["color"] if filled else "none",
                       edgecolors="white" if filled else style["color"], s=55, label=label, zorder=4,
                       linewidths=0.5 if filled else 1.2)
    chosen = runs[used & usable_for_boundary(runs)]
    found = onset_boundary(depth_key(chosen), chosen["fr0"], chosen["flow_class_name"], bounds=True)
    boundary = found[found["bound"] == "midpoint"]
    notes = []
    if not boundary.empty:
        ax.plot(boundary["h0_over_D"], boundary["fr0_onset"], "-", color="#D55E00", lw=2.2, marker="_", ms=14,
                label="SPH onset boundary (midpoint)", zorder=3)
    else:
        notes.append("No SPH onset boundary: no h0/D has both a no-turning and a helical run.")
    keys = depth_key(chosen).round(6)
    for bound, style in BOUND_STYLE.items():
        sel = found[found["bound"] == bound]
        if not sel.empty:  # on the run that gives the bound, where the map draws it (its achieved h0/D)
            x = [float(chosen.loc[(keys == round(h, 6)) & np.isclose(chosen["fr0"], f), "h0_over_D"].iloc[0])
                 for h, f in zip(sel["h0_over_D"], sel["fr0_onset"])]
            ax.scatter(x, sel["fr0_onset"], marker=style["marker"], s=700, facecolors="none",
                       edgecolors="#D55E00", linewidths=1.8, zorder=5, label=style["label"], clip_on=False)
    if why:
        notes.append(why)
    notes += _draw_curves(ax, curves, geometries, undrawn)
    if experiment_on_map(geometries):
        _draw_experiment(ax)
    lo, hi = ax.get_ylim()  # room for the bounds' arrows (about a tenth of the axis) inside the axes
    upper, lower = (found.loc[found["bound"] == b, "fr0_onset"] for b in ("upper", "lower"))
    ax.set_ylim(min(lo, float(upper.min()) - 0.12 * (hi - lo)) if len(upper) else lo,
                max(hi, float(lower.max()) + 0.12 * (hi - lo)) if len(lower) else hi)
    ax.set_xlabel("relative depth h0/D [-]")
    ax.set_ylabel("Froude number Fr0 = Q / sqrt(g D h0⁴) [-]")
    ax.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    handles = [Line2D([], [], ls="none", marker=BOUND_STYLE[b]["legend"], ms=12, mew=1.6, mec="#D55E00",
                      mfc="none") if (b := next((k for k, v in BOUND_STYLE.items() if v["label"] == lab), None))
               else h for h, lab in zip(handles, labels)]  # the bounds' legend marker at a legend's size
    half = ax.figure.get_figwidth() * 72.0 / 2 - 40.0  # points a legend column may take, beside its marker
    labels = [textwrap.fill(lab.replace(" = ", "\u00a0=\u00a0"), max(24, int(half / (0.55 * 7.5))))
              for lab in labels]  # two columns fit the figure; "β = 22.5°" stays on one line
    ax.legend(handles, labels, fontsize=7.5, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncols=2,
              borderaxespad=0.0, frameon=False)
    return ax, notes


def _marker_groups(runs: pd.DataFrame, used: pd.Series) -> dict[str, pd.DataFrame]:
    """Runs of one class by marker: filled (""), or hollow with the reason they stay out of the boundary."""
    met = runs["gauge_met"].astype(bool) if "gauge_met" in runs else pd.Series(True, index=runs.index)
    known = runs["gauge_known"].astype(bool) if "gauge_known" in runs else pd.Series(True, index=runs.index)
    in_setting = used.reindex(runs.index).fillna(False).astype(bool)
    missed = known & ~met & in_setting
    unknown = ~known & in_setting
    return {"": runs[in_setting & met], "missed the gauge depth (hollow)": runs[missed],
            "no steady gauge depth (hollow)": runs[unknown],
            "other numerics (hollow)": runs[~in_setting]}


def onset_map_figure(runs: pd.DataFrame, curves, geometries, folder: Path, caption: str):
    """Save the onset map; returns (figure, notes, boundary table).

    The caption gets the experiment (where it is drawn), what the hollow markers and the bounds
    mean, and the curves that are not drawn with their citations.
    """
    fig, ax = new_figure(7.6, 6.4)
    undrawn: list = []
    ax, notes = plot_onset_map(runs, curves, geometries, ax, undrawn)
    labels = ax.get_legend_handles_labels()[1]
    extra = []
    if experiment_on_map(geometries):
        extra.append(experiment_text())
    if any("hollow" in lab for lab in labels):
        extra.append("Hollow markers: runs that do not bound the onset, each kind named in the legend (inconclusive: "
                     "never steady; missed the gauge depth: achieved h0 off the asked one by more than the gauge "
                     "tolerance; no steady gauge depth: the inflow it had is not known; other numerics).")
    if any(lab == BOUND_STYLE["upper"]["label"] for lab in labels):
        extra.append("Bar with a downward arrow: an upper bound on the onset Fr0 at an h0/D where every run that "
                     "may bound the onset was helical, drawn on the lowest Fr0 one.")
    if any(lab == BOUND_STYLE["lower"]["label"] for lab in labels):
        extra.append("Bar with an upward arrow: a lower bound at an h0/D where no run was helical.")
    text = undrawn_curves_text(undrawn)
    if text:
        extra.append(text)
    saved = save_figure(fig, folder, "onset_map", " ".join([caption] + extra))
    return saved, notes, boundary_table(runs)


def _bound_text(row):
    """The onset cell: the midpoint as a number, a bound as "< 1.1" or "> 3.3" (so in the CSV too)."""
    if row["bound"] == "upper":
        return f"< {row['fr0_onset']:.3g}"
    if row["bound"] == "lower":
        return f"> {row['fr0_onset']:.3g}"
    return row["fr0_onset"]


def _fr0_cell(value) -> str:
    return value if isinstance(value, str) else format(value, ".3g")


BOUND_WORDS = {"midpoint": "midpoint of the bracket", "upper": "upper bound: helical at the lowest Fr0 run",
               "lower": "lower bound: no helical run"}


def boundary_table(runs: pd.DataFrame) -> Table:
    used, why = boundary_selection(runs)
    left_out = int((used & ~usable_for_boundary(runs) & runs["flow_class_name"].isin(BOUNDING_NAMES + (FLOW_CLASSES[INCONCLUSIVE],))).sum())
    runs = runs[used & usable_for_boundary(runs)]
    b = onset_boundary(depth_key(runs), runs["fr0"], runs["flow_class_name"], bounds=True)
    rows = [dict(r, fr0_onset=_bound_text(r), bound=BOUND_WORDS[r["bound"]],
                 overlap="yes (classes overlap)" if r["overlap"] else "no",
                 fr0_no_turning_max=r["fr0_no_turning_max"] if r["bound"] != "upper" else "none",
                 fr0_helical_min=r["fr0_helical_min"] if r["bound"] != "lower" else "none")
            for r in b.to_dict("records")]
    notes = [why] if why else []
    if any(r["bound"] != BOUND_WORDS["midpoint"] for r in rows):
        notes.append("< x: every run at that h0/D that bounds the onset was helical, down to the lowest Fr0 run "
                     "(x), so the onset lies below it (for the onset search: helical flow already at its "
                     "froude_min); > x: no run there was helical, up to x.")
    if left_out:
        notes.append(f"{left_out} run(s) left out of the boundary: inconclusive, or their achieved gauge depth "
                     f"missed h0 by more than the gauge tolerance (hollow markers on the map).")
    if not rows:
        notes.append("No h0/D has a no-turning or a helical run that established its class at its gauge depth, "
                     "so no boundary.")
    return Table(name="onset_boundary",
                 caption="SPH onset boundary: per h0/D asked for, the midpoint between the highest no-turning Fr0 "
                         "and the lowest helical Fr0 where both exist, else the bound the runs give.",
                 columns=[Column("h0_over_D", "h0/D", r"$h_0/D$", ".3g"),
                          Column("fr0_no_turning_max", "highest no-turning Fr0", fmt=_fr0_cell),
                          Column("fr0_helical_min", "lowest helical Fr0", fmt=_fr0_cell),
                          Column("fr0_onset", "onset Fr0", fmt=_fr0_cell),
                          Column("bound", "from"),
                          Column("overlap", "overlap")],
                 rows=rows, notes=notes)


__all__ = ["achieved_inflow", "usable_for_boundary", "onset_boundary", "numerics_setting", "boundary_selection",
           "depth_key", "experiment_on_map", "experiment_text", "undrawn_curves_text", "plot_onset_map",
           "onset_map_figure", "boundary_table", "BOUND_STYLE"]
