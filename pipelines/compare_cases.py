"""Do two ways of setting up the same run give the same steady flow in the bend?

    python pipelines/compare_cases.py STUDY --reference-case LABEL [--tolerance-dp 1] [--out results]
    python pipelines/compare_cases.py STUDY --vary scene.prefill_extent --reference upstream

Runs the study (complete runs are reused, as with ``sphflow sweep``; ``--no-run`` only reads
them), then compares runs with their reference: with ``--reference-case`` every other run
against that case; with ``--vary KEY --reference VALUE`` each run against the run whose KEY
holds VALUE and whose other parameters are its own (so a grid over dp x KEY compares within
each dp). For each pair: the flow class, beta_crown and beta_invert (in bend sections), xi
against the two runs' noise (each run's xi over the two windows of its steady window, averaged
alone: sphflow.diagnostics.steady_replay.window_halves), the gauge depth against the scene's
gauge tolerance, the steady mean surface elevation on the outer and the inner wall at every
bend section in units of dp, and what each run cost (simulated time, particle-steps, wall
time). A pair "agrees" when the class is the same, each angle within one section, both walls
within the tolerance at every bend section (default 1 dp: a wall elevation is the top of a
band of particles, so one dp is what the probe resolves), the gauge depths within the gauge
tolerance of each other and xi within the noise (a lower bound on xi's uncertainty: at 15 mm a
change of the summation order alone moved xi by four times its window noise,
docs/performance.md, so a pair that differs only in xi needs more runs before it means
anything). Writes ``<out>/<study>/comparison.csv`` (one
row per pair) and, per pair, ``comparison_<label>.csv`` and ``.png`` of the wall profiles.
Exit status 1 when a pair does not agree or a run did not complete.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from sphflow.config import flatten, to_dict
from sphflow.diagnostics.classify import class_name
from sphflow.diagnostics.steady_replay import window_halves
from sphflow.io.runfile import read_run_file
from sphflow.report.figures import new_figure, save_figure
from sphflow.report.profiles import bend_profile
from sphflow.study.spec import load_study
from sphflow.study.sweep import summary_lines, sweep


def wall_table(run, reference, dp: float) -> pd.DataFrame:
    """Per bend section: both runs' outer and inner mean elevations and their differences in dp."""
    theta, outer = bend_profile(run, "outer")
    theta_ref, outer_ref = bend_profile(reference, "outer")
    if not np.allclose(theta, theta_ref):
        raise SystemExit("the two runs do not have the same bend sections; compare needs the same bend")
    _, inner = bend_profile(run, "inner")
    _, inner_ref = bend_profile(reference, "inner")
    return pd.DataFrame({
        "theta_deg": theta,
        "outer_m": outer, "outer_reference_m": outer_ref, "outer_difference_dp": (outer - outer_ref) / dp,
        "inner_m": inner, "inner_reference_m": inner_ref, "inner_difference_dp": (inner - inner_ref) / dp,
    })


def angle_sections(a: float, b: float, step_deg: float) -> float:
    """Difference of two wave angles in bend sections; 0 when both are missing, inf when one is."""
    if math.isnan(a) and math.isnan(b):
        return 0.0
    if math.isnan(a) or math.isnan(b):
        return math.inf
    return abs(a - b) / step_deg


def xi_noise(ds) -> float:
    halves = window_halves(ds)
    return abs(halves[0].xi - halves[1].xi) if halves else math.nan


def compare_pair(label: str, spec, ds, ref_label: str, ref_spec, ref_ds, tolerance_dp: float) -> tuple[dict, pd.DataFrame]:
    config = spec.config
    dp, scene = config.numerics.dp, config.scene
    table = wall_table(ds, ref_ds, dp)
    worst = {side: float(np.nanmax(np.abs(table[f"{side}_difference_dp"]))) if len(table) else math.nan
             for side in ("outer", "inner")}
    missing = {side: int(np.count_nonzero(np.isfinite(table[f"{side}_m"]) != np.isfinite(table[f"{side}_reference_m"])))
               for side in ("outer", "inner")}
    step = float(scene.section_step_deg)
    row = {"run": label, "reference": ref_label, "run_id": spec.run_id, "reference_run_id": ref_spec.run_id}
    for name in ("flow_class", "beta_crown", "beta_invert", "xi", "gauge_depth_mean", "steady_from"):
        row[name] = float(ds[name])
        row[f"reference_{name}"] = float(ref_ds[name])
    row["class"], row["reference_class"] = class_name(int(ds["flow_class"])), class_name(int(ref_ds["flow_class"]))
    row["beta_crown_sections"] = angle_sections(row["beta_crown"], row["reference_beta_crown"], step)
    row["beta_invert_sections"] = angle_sections(row["beta_invert"], row["reference_beta_invert"], step)
    row["xi_noise"] = xi_noise(ds) + xi_noise(ref_ds)
    h0 = scene.h0_over_D * scene.diameter
    row["gauge_difference_rel"] = abs(row["gauge_depth_mean"] - row["reference_gauge_depth_mean"]) / h0
    row["gauge_tolerance_rel"] = float(scene.gauge_tolerance)
    row["outer_worst_dp"], row["inner_worst_dp"] = worst["outer"], worst["inner"]
    row["sections_wet_in_one_only"] = missing["outer"] + missing["inner"]
    for name in ("simulated_time_s", "particle_steps", "wall_time_s"):
        row[name] = float(ds.attrs[name])
        row[f"reference_{name}"] = float(ref_ds.attrs[name])
    checks = {
        "same class": row["flow_class"] == row["reference_flow_class"],
        "beta_crown within 1 section": row["beta_crown_sections"] <= 1.0,
        "beta_invert within 1 section": row["beta_invert_sections"] <= 1.0,
        f"walls within {tolerance_dp:g} dp": all(math.isfinite(w) and w <= tolerance_dp for w in worst.values())
        and row["sections_wet_in_one_only"] == 0,
        "gauge within its tolerance": row["gauge_difference_rel"] <= row["gauge_tolerance_rel"],
        "xi within the noise": math.isfinite(row["xi_noise"]) and abs(row["xi"] - row["reference_xi"]) <= row["xi_noise"],
    }
    row["failed"] = "; ".join(name for name, ok in checks.items() if not ok)
    row["agrees"] = not row["failed"]
    return row, table


def plot(table: pd.DataFrame, label: str, ref_label: str, diameter: float, path: Path) -> None:
    fig, ax = new_figure(6.0, 3.6)
    ax.plot(table.theta_deg, table.outer_reference_m, "-", color="#D55E00", label=f"outer wall, {ref_label}")
    ax.plot(table.theta_deg, table.outer_m, "^", color="#D55E00", ms=4, label=f"outer wall, {label}")
    ax.plot(table.theta_deg, table.inner_reference_m, "-", color="#0072B2", label=f"inner wall, {ref_label}")
    ax.plot(table.theta_deg, table.inner_m, "o", color="#0072B2", ms=4, label=f"inner wall, {label}")
    ax.axhline(diameter, color="0.4", lw=0.8, ls="--", label="crown")
    ax.set_xlabel("θ from the bend start [°]")
    ax.set_ylabel("steady mean surface elevation [m]")
    ax.legend(fontsize=7, loc="lower right")
    save_figure(fig, path.parent, path.stem, f"{label} against {ref_label}")


def parse_value(text: str):
    """A command-line value as the study file would hold it: true/false, a number, or a string."""
    try:
        return json.loads(text)
    except (json.JSONDecodeError, TypeError):
        return text


def same_value(a, b) -> bool:
    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(a, b, rel_tol=1e-12, abs_tol=0.0)
    return a == b


def reference_of(spec, runs, vary: str, value) -> str | None:
    """The label of the run that differs from ``spec`` only in ``vary``, which holds ``value`` there."""
    mine = {k: v for k, v in flatten(to_dict(spec.config, include_output=False)).items() if k != vary}
    for label, other in runs.items():
        theirs = flatten(to_dict(other.config, include_output=False))
        if same_value(theirs.get(vary), value) and {k: v for k, v in theirs.items() if k != vary} == mine:
            return label
    return None


def pairs(study, reference_case: str | None, vary: str | None, value) -> list[tuple[str, str]]:
    runs = {spec.label: spec for spec in study.runs}
    if reference_case is not None:
        if reference_case not in runs:
            raise SystemExit(f"--reference-case = {reference_case!r} is not a case of {study.name}: "
                             f"allowed {', '.join(map(repr, runs))}")
        return [(label, reference_case) for label in runs if label != reference_case]
    out = []
    value = parse_value(value) if isinstance(value, str) else value
    for label, spec in runs.items():
        if same_value(flatten(to_dict(spec.config, include_output=False)).get(vary), value):
            continue
        ref = reference_of(spec, runs, vary, value)
        if ref is None:
            raise SystemExit(f"run {label!r} has no reference run with {vary} = {value!r} and its other parameters")
        out.append((label, ref))
    if not out:
        raise SystemExit(f"no run of {study.name} differs from a reference in {vary}")
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("study", help="study file, e.g. studies/prefill_extent.toml")
    parser.add_argument("--reference-case", help="compare every other run with this case label")
    parser.add_argument("--vary", help="parameter (SECTION.KEY) the compared runs differ in")
    parser.add_argument("--reference", help="with --vary: the value of the reference runs")
    parser.add_argument("--out", default="results", help="results folder (default results)")
    parser.add_argument("--tolerance-dp", type=float, default=1.0, help="allowed wall difference in dp (default 1)")
    parser.add_argument("--no-run", action="store_true", help="compare the runs already there, run nothing")
    args = parser.parse_args(argv)
    if not (args.tolerance_dp > 0):
        parser.error(f"--tolerance-dp = {args.tolerance_dp!r} is out of range: allowed > 0")
    if (args.reference_case is None) == (args.vary is None) or (args.vary is None) != (args.reference is None):
        parser.error("give either --reference-case LABEL or both --vary KEY and --reference VALUE")
    study = load_study(args.study)
    todo = pairs(study, args.reference_case, args.vary, args.reference)
    if not args.no_run:
        print("\n".join(summary_lines(sweep(study, args.out))))
    runs = {spec.label: spec for spec in study.runs}
    folder = Path(args.out) / study.name
    datasets = {}
    for label in {name for pair in todo for name in pair}:
        path = folder / "runs" / f"{runs[label].run_id}.nc"
        if not path.exists():
            print(f"run {label} ({runs[label].run_id}) is not complete; see {folder / 'logs'}", file=sys.stderr)
            return 1
        datasets[label] = read_run_file(path)
    rows = []
    for label, ref in todo:
        row, table = compare_pair(label, runs[label], datasets[label], ref, runs[ref], datasets[ref], args.tolerance_dp)
        stem = "comparison_" + re.sub(r"[^A-Za-z0-9_.=-]+", "_", label)
        table.to_csv(folder / f"{stem}.csv", index=False)
        plot(table, label, ref, runs[label].config.scene.diameter, folder / f"{stem}.png")
        rows.append(row)
        print(f"{label} against {ref}: {row['class']} / {row['reference_class']}; beta_crown {row['beta_crown']:g} / "
              f"{row['reference_beta_crown']:g} deg, beta_invert {row['beta_invert']:g} / {row['reference_beta_invert']:g} "
              f"deg; xi {row['xi']:.4f} / {row['reference_xi']:.4f} (noise {row['xi_noise']:.4f}); gauge "
              f"{row['gauge_depth_mean']:.4f} / {row['reference_gauge_depth_mean']:.4f} m; walls: outer "
              f"{row['outer_worst_dp']:.2f} dp, inner {row['inner_worst_dp']:.2f} dp at worst; stopped at "
              f"{row['simulated_time_s']:.2f} / {row['reference_simulated_time_s']:.2f} s, "
              f"{row['particle_steps'] / 1e9:.2f}G / {row['reference_particle_steps'] / 1e9:.2f}G particle-steps, "
              f"wall {row['wall_time_s']:.0f} / {row['reference_wall_time_s']:.0f} s")
        print(("AGREES" if row["agrees"] else "DIFFERS: " + row["failed"]) + f"; wrote {folder / stem}.csv and .png")
    pd.DataFrame(rows).to_csv(folder / "comparison.csv", index=False)
    print(f"wrote {folder / 'comparison.csv'}")
    return 0 if all(row["agrees"] for row in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
