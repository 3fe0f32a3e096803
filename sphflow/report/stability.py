"""Stability map: which numerical settings ran stable, which failed, and why.

The reference paper notes that with α = 0 the Shepard filter is needed for a stable run (sec. 4) and
picks Courant 0.3, c0 ≈ 30 m/s and δz = 2Δp0 (secs 1, 3). This module lays every run of
every study out over the spacing and those five settings, read from the run's ``parameters``
JSON: ``numerics.dp``, ``numerics.alpha``, ``numerics.shepard_every``, ``numerics.courant``,
``fluid.sound_speed`` and ``scene.buffer_offset_dp``.

Outcome per run: **stable** (complete, flow class 0-2), **unstable** (flow class 3: the run
finished but the stability detectors flagged it) or **failed** (no complete run file:
crashed, missing or unreadable). ``failure_reason`` says why. The table also counts the
stable runs that never became steady (no steady window before t_end, so no steady means) and
names the flow classes the stable runs ended in: a setting can run without failing and still
turn the flow into something else (for example choking when the inflow column touches the
wall).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from ..diagnostics.classify import FLOW_CLASSES, NO_RESULT, UNSTABLE, class_name
from .figures import SavedFigure, new_figure, save_figure
from .tables import Column, Table

PARAMETERS = {
    "numerics.dp": ("Δp0 [m]", r"$\Delta p_0$ [m]", " m"),
    "numerics.alpha": ("α", r"$\alpha$", ""),
    "numerics.shepard_every": ("Shepard every [steps]", r"Shepard every [steps]", " steps"),
    "numerics.courant": ("Courant", "Courant", ""),
    "fluid.sound_speed": ("c0 [m/s]", r"$c_0$ [m/s]", " m/s"),
    "scene.buffer_offset_dp": ("δz/Δp0", r"$\delta z/\Delta p_0$", ""),
}
"""dotted parameter -> (header, LaTeX header, unit suffix for sentences)."""
OUTCOMES = ("stable", "unstable", "failed")
OUTCOME_STYLE = {"stable": {"color": "#009E73", "hatch": ""},
                 "unstable": {"color": "#000000", "hatch": "//"},
                 "failed": {"color": "#D55E00", "hatch": ".."}}


def outcome(row) -> str:
    """'stable', 'unstable' or 'failed' for one run row (see the module docstring)."""
    if row.get("status") != "complete":
        return "failed"
    if class_name(row.get("flow_class")) == FLOW_CLASSES[UNSTABLE]:
        return "unstable"
    return "stable"


def _key(value) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "–"
    return f"{value:g}" if isinstance(value, (int, float)) else str(value)


def combinations(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per distinct setting of :data:`PARAMETERS`: counts per outcome and the reasons."""
    frame = runs.copy()
    for p in PARAMETERS:
        if p not in frame:
            frame[p] = math.nan
    frame["outcome"] = [outcome(r) for r in frame.to_dict("records")]
    keys = frame[list(PARAMETERS)].apply(lambda col: col.map(_key))
    frame["_combo"] = keys.apply(lambda r: json.dumps(list(r)), axis=1)
    out = []
    for combo, group in frame.groupby("_combo", sort=False):
        rec = dict(zip(PARAMETERS, json.loads(combo)))
        for name in OUTCOMES:
            rec[name] = int((group["outcome"] == name).sum())
        rec["runs"] = len(group)
        stable = group[group["outcome"] == "stable"]
        steady_from = stable["steady_from"] if "steady_from" in stable else pd.Series(math.nan, index=stable.index)
        rec["not_steady"] = int(steady_from.isna().sum())
        classes = stable["flow_class"].dropna().astype(int) if "flow_class" in stable else pd.Series([], dtype=int)
        rec["classes"] = ", ".join(class_name(c) for c in sorted(set(classes)) if class_name(c) != NO_RESULT)
        reasons = sorted({r for r in group["failure_reason"].fillna("") if r})
        rec["reasons"] = "; ".join(reasons)
        out.append(rec)
    return pd.DataFrame(out)


def stability_table(runs: pd.DataFrame) -> Table:
    combos = combinations(runs)
    columns = [Column(p, label, latex) for p, (label, latex, _) in PARAMETERS.items()]
    columns += [Column("runs", "runs"), Column("stable", "stable"),
                Column("not_steady", "of which never steady"), Column("classes", "flow class(es)", empty=""),
                Column("unstable", "unstable"), Column("failed", "failed"),
                Column("reasons", "failure reason(s)", empty="")]
    rows = [{k: (v if v != "–" else None) for k, v in rec.items()} for rec in combos.to_dict("records")]
    return Table(name="stability", caption="Stability of every run by numerical setting (all studies). "
                 "stable: complete with flow class 0-2 (never steady: no steady window before t_end); "
                 "unstable: flow class 3; failed: no complete run file.",
                 columns=columns, rows=rows,
                 notes=["A – in a parameter column means the run's parameters JSON does not hold it."]
                 if any(r[p] is None for r in rows for p in PARAMETERS) else [])


def _setting_text(p: str, value: str) -> str:
    label, _, unit = PARAMETERS[p]
    return f"{label.split(' [')[0]} = {value}{unit if value != '–' else ''}"


BASE_DIFFERS = "differs by study"
"""The baseline value of a parameter whose studies' base settings disagree: every bar names it."""


def base_setting(bases: list[dict]) -> dict:
    """The studies' own base setting per parameter (as the table writes it), from their base
    configurations (``StudyResults.base``); :data:`BASE_DIFFERS` where they disagree, left out where
    none gives it."""
    out = {}
    for p in PARAMETERS:
        values = {_key(b[p]) for b in bases if p in b}
        if values:
            out[p] = values.pop() if len(values) == 1 else BASE_DIFFERS
    return out


def reference_setting(combos: pd.DataFrame, base: dict | None = None) -> dict:
    """The baseline the others deviate from: the studies' own base setting (``base``, see
    :func:`base_setting`) where it gives a parameter; otherwise, per parameter, the value most
    runs share.

    Taken parameter by parameter, so that a one-at-a-time study (each case changes one
    setting) gets its real baseline even when every combination holds a single run.
    """
    base = base or {}
    return {p: base[p] if p in base else combos.groupby(p, sort=False)["runs"].sum().idxmax() for p in PARAMETERS}


def setting_labels(combos: pd.DataFrame, reference: dict) -> list[str]:
    """Each setting named by how it differs from the reference ('baseline' for the reference)."""
    labels = []
    for rec in combos.to_dict("records"):
        diff = [_setting_text(p, rec[p]) for p in PARAMETERS if rec[p] != reference[p]]
        labels.append(", ".join(diff) if diff else "baseline")
    return labels


def stability_figure(runs: pd.DataFrame, folder: Path, base: dict | None = None) -> SavedFigure:
    """One horizontal bar per numerical setting, split by outcome (runs stable / unstable / failed).

    Settings are named by what differs from the most common one (the baseline, spelled out in
    the caption), which reads well for the paper's "one safeguard at a time" studies and for
    grids alike. Outcomes differ in colour and hatching, so the chart survives grey-scale print.
    """
    combos = combinations(runs)
    reference = reference_setting(combos, base)
    labels = setting_labels(combos, reference)
    order = np.argsort([0 if lab == "baseline" else 1 for lab in labels], kind="stable")
    combos, labels = combos.iloc[order].reset_index(drop=True), [labels[i] for i in order]
    fig, ax = new_figure(7.2, 1.3 + 0.42 * len(combos))
    y = np.arange(len(combos))[::-1]
    left = np.zeros(len(combos))
    for name in OUTCOMES:
        counts = combos[name].to_numpy(float)
        style = OUTCOME_STYLE[name]
        ax.barh(y, counts, left=left, color=style["color"], hatch=style["hatch"], edgecolor="white",
                label=name, height=0.65)
        for yi, li, ci in zip(y, left, counts):
            if ci:
                ax.text(li + ci / 2, yi, f"{int(ci)}", ha="center", va="center", fontsize=8, color="white",
                        fontweight="bold", bbox={"boxstyle": "round,pad=0.15", "fc": style["color"], "ec": "none"})
        left += counts
    ax.set_yticks(y, labels, fontsize=8)
    ax.set_xlabel("runs")
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.grid(alpha=0.3, axis="x")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    baseline = ", ".join(_setting_text(p, reference[p]) for p in PARAMETERS if reference[p] != BASE_DIFFERS)
    differs = [PARAMETERS[p][0].split(" [")[0] for p in PARAMETERS if reference[p] == BASE_DIFFERS]
    whose = "the studies' own base setting" if base else "per parameter the value most runs share"
    caption = (f"Stability map (all studies): runs per numerical setting by outcome (green stable, black unstable, "
               f"orange failed). Baseline ({whose}): {baseline}"
               + (f"; {', '.join(differs)} differ between the studies' base settings, so every bar names them"
                  if differs else "")
               + "; other bars name what differs from it. Failure reasons are in the table below.")
    return save_figure(fig, folder, "stability_map", caption)


__all__ = ["PARAMETERS", "OUTCOMES", "outcome", "combinations", "base_setting", "reference_setting", "setting_labels",
           "stability_table", "stability_figure"]
