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

A run that never became steady has no steady means, so by default its pair cannot agree.
``--unsteady-last`` averages such a run over the last two steady windows of its record instead
(sphflow.diagnostics.steady_replay.last_windows: the runner's own summary over that span), and
the pair's line and row say so (``averaged_over``): an estimate of a flow that was still
changing, not a steady result.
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
from sphflow.diagnostics.steady_replay import last_windows, window_halves
from sphflow.io.runfile import read_run_file
from sphflow.report.figures import new_figure, save_figure
from sphflow.report.profiles import bend_profile
from sphflow.study.spec import load_study
from sphflow.study.sweep import summary_lines, sweep


def wall_table(run, reference, dp: float) -> pd.DataFrame:
    """Per bend section: both runs' outer and inner mean elevations, their differences in dp, and
    the sum of the two runs' own window-to-window differences there in dp (how much each mean
    moves from one window to the next: for reading a difference, not part of the check)."""
    theta, outer = bend_profile(run, "outer")
    theta_ref, outer_ref = bend_profile(reference, "outer")
    if not np.allclose(theta, theta_ref):
        raise SystemExit("the two runs do not have the same bend sections; compare needs the same bend")
    columns = {"theta_deg": theta}
    for side in ("outer", "inner"):
        _, z = bend_profile(run, side)
        _, z_ref = bend_profile(reference, side)
        noise = bend_profile(run, side, "mean_surface_noise")[1] + bend_profile(reference, side, "mean_surface_noise")[1]
        columns.update({f"{side}_m": z, f"{side}_reference_m": z_ref, f"{side}_difference_dp": (z - z_ref) / dp,
                        f"{side}_window_noise_dp": noise / dp})
    return pd.DataFrame(columns)


def angle_sections(a: float, b: float, step_deg: float) -> float:
    """Difference of two wave angles in bend sections; 0 when both are missing, inf when one is."""
    if math.isnan(a) and math.isnan(b):
        return 0.0
    if math.isnan(a) or math.isnan(b):
        return math.inf
    return abs(a - b) / step_deg


def xi_noise(ds) -> float:
    return float(ds.attrs["xi_noise"])


STEADY_WINDOW = "steady window"


def as_compared(ds, unsteady_last: bool = False):
    """The run file as compared, with what its two averaging windows say of its noise: attribute
    ``xi_noise`` (their xi difference) and variable ``mean_surface_noise`` (section, side; their
    mean surface difference [m]), NaN for a run that never became steady. For such a run, with
    ``unsteady_last``, a copy whose angles, xi, gauge depth and mean surface are those of its last
    two steady windows instead; its flow class stays the file's (the class rules need a steady
    window, so the file's class is the one its evidence allows). Attribute ``averaged_over`` says
    which."""
    over = STEADY_WINDOW
    halves = window_halves(ds)
    if halves is None and unsteady_last:
        whole, *halves = last_windows(ds)
        ds = ds.assign(
            beta_crown=whole.angles["beta_crown"], beta_invert=whole.angles["beta_invert"],
            xi=whole.xi, gauge_depth_mean=whole.gauge_mean, steady_from=halves[0].steady_from,
            mean_surface_elevation=(ds["mean_surface_elevation"].dims, whole.mean_surface))
        over = (f"never steady: averaged over the last two {2 * halves[0].window_s:g} s windows of its record, "
                f"{halves[0].steady_from:.2f}-{halves[1].stop:.2f} s")
    dims = ds["mean_surface_elevation"].dims
    if halves is None:
        return ds.assign(mean_surface_noise=(dims, np.full(ds["mean_surface_elevation"].shape, np.nan))).assign_attrs(
            averaged_over=over, xi_noise=math.nan)
    older, newer = halves
    return ds.assign(mean_surface_noise=(dims, np.abs(older.mean_surface - newer.mean_surface))).assign_attrs(
        averaged_over=over, xi_noise=abs(older.xi - newer.xi))


def compare_pair(label: str, spec, ds, ref_label: str, ref_spec, ref_ds, tolerance_dp: float) -> tuple[dict, pd.DataFrame]:
    ds, ref_ds = (d if "xi_noise" in d.attrs else as_compared(d) for d in (ds, ref_ds))
    config = spec.config
    dp, scene = config.numerics.dp, config.scene
    table = wall_table(ds, ref_ds, dp)
    worst, worst_at = {}, {}
    for side in ("outer", "inner"):
        difference = np.abs(table[f"{side}_difference_dp"].to_numpy())
        k = int(np.nanargmax(difference)) if np.isfinite(difference).any() else None
        worst[side] = float(difference[k]) if k is not None else math.nan
        worst_at[side] = (float(table.theta_deg.iloc[k]), float(table[f"{side}_window_noise_dp"].iloc[k])) \
            if k is not None else (math.nan, math.nan)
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
    for side in ("outer", "inner"):
        row[f"{side}_worst_at_deg"], row[f"{side}_worst_window_noise_dp"] = worst_at[side]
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
    row["averaged_over"] = ds.attrs.get("averaged_over", STEADY_WINDOW)
    row["reference_averaged_over"] = ref_ds.attrs.get("averaged_over", STEADY_WINDOW)
    return row, table


def worst_text(row: dict, side: str) -> str:
    return (f"at {row[f'{side}_worst_at_deg']:g} deg, where the runs' own windows differ by "
            f"{row[f'{side}_worst_window_noise_dp']:.2f} dp")


def plot(table: pd.DataFrame, label: str, ref_label: str, diameter: float, path: Path) -> None:
    fig, ax = new_figure(6.0, 3.6)
    ax.plot(table.theta_deg, table.outer_reference_m, "-", color="#D55E00", label=f"outer wall, {ref_label}")
    ax.plot(table.theta_deg, table.outer_m, "^", color="#D55E00", ms=4, label=f"outer wall, {label}")
    ax.plot(table.theta_deg, table.inner_reference_m, "-", color="#0072B2", label=f"inner wall, {ref_label}")
    ax.plot(table.theta_deg, table.inner_m, "o", color="#0072B2", ms=4, label=f"inner wall, {label}")
    ax.axhline(diameter, color="0.4", lw=0.8, ls="--", label="crown")
    ax.set_xlabel("θ from the bend start [°]")
    ax.set_ylabel("mean surface elevation [m]")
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
    parser.add_argument("--unsteady-last", action="store_true",
                        help="average a run that never became steady over the last two steady windows of its "
                             "record (an estimate, said so in the output) instead of leaving it without means")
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
        datasets[label] = as_compared(read_run_file(path), args.unsteady_last)
    rows = []
    for label, ref in todo:
        row, table = compare_pair(label, runs[label], datasets[label], ref, runs[ref], datasets[ref], args.tolerance_dp)
        stem = "comparison_" + re.sub(r"[^A-Za-z0-9_.=-]+", "_", label)
        table.to_csv(folder / f"{stem}.csv", index=False)
        shown = [name if over == STEADY_WINDOW else f"{name} (never steady: its last windows)"
                 for name, over in ((label, row["averaged_over"]), (ref, row["reference_averaged_over"]))]
        plot(table, *shown, runs[label].config.scene.diameter, folder / f"{stem}.png")
        rows.append(row)
        print(f"{label} against {ref}: {row['class']} / {row['reference_class']}; beta_crown {row['beta_crown']:g} / "
              f"{row['reference_beta_crown']:g} deg, beta_invert {row['beta_invert']:g} / {row['reference_beta_invert']:g} "
              f"deg; xi {row['xi']:.4f} / {row['reference_xi']:.4f} (noise {row['xi_noise']:.4f}); gauge "
              f"{row['gauge_depth_mean']:.4f} / {row['reference_gauge_depth_mean']:.4f} m; walls at worst: outer "
              f"{row['outer_worst_dp']:.2f} dp ({worst_text(row, 'outer')}), inner {row['inner_worst_dp']:.2f} dp "
              f"({worst_text(row, 'inner')}); stopped at "
              f"{row['simulated_time_s']:.2f} / {row['reference_simulated_time_s']:.2f} s, "
              f"{row['particle_steps'] / 1e9:.2f}G / {row['reference_particle_steps'] / 1e9:.2f}G particle-steps, "
              f"wall {row['wall_time_s']:.0f} / {row['reference_wall_time_s']:.0f} s")
        for name, over in ((label, row["averaged_over"]), (ref, row["reference_averaged_over"])):
            if over != STEADY_WINDOW:
                print(f"  ESTIMATE: {name} {over}")
        print(("AGREES" if row["agrees"] else "DIFFERS, fails: " + row["failed"]) + f"; wrote {folder / stem}.csv and .png")
    pd.DataFrame(rows).to_csv(folder / "comparison.csv", index=False)
    print(f"wrote {folder / 'comparison.csv'}")
    return 0 if all(row["agrees"] for row in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
