"""Do the shortened, prefilled pipe-bend scenes reproduce the full one?

    python pipelines/scene_length_check.py [--out results] [--tolerance-dp 3]

Runs studies/scene_length.toml (complete runs are reused, as with ``sphflow sweep``), then
compares each shortened case with the case ``full`` on the bend: the steady mean surface
elevation on the outer and the inner wall at every bend section, the flow class, beta and the
gauge depth. Writes ``<out>/scene_length/comparison_<case>.csv`` and ``.png`` and prints the
largest difference in units of dp. Exit status 1 when a wall differs by more than the tolerance
(default 3 dp: a wall elevation is the top of a band of particles, so each run's mean is
known to about 1 dp, and a difference of two such means to about 2 dp) or the classes differ.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from sphflow.diagnostics.classify import FLOW_CLASSES
from sphflow.io.runfile import read_run_file
from sphflow.report.figures import new_figure, save_figure
from sphflow.report.profiles import bend_profile
from sphflow.study.spec import load_study
from sphflow.study.sweep import sweep, summary_lines

STUDY = Path(__file__).resolve().parent.parent / "studies" / "scene_length.toml"


def compare(short_ds, full_ds, dp: float) -> pd.DataFrame:
    """Per bend section: both runs' outer and inner mean elevations and their differences in dp."""
    theta, outer_short = bend_profile(short_ds, "outer")
    theta_full, outer_full = bend_profile(full_ds, "outer")
    if not np.allclose(theta, theta_full):
        raise SystemExit("the two runs do not have the same bend sections; compare needs the same geometry")
    _, inner_short = bend_profile(short_ds, "inner")
    _, inner_full = bend_profile(full_ds, "inner")
    return pd.DataFrame({
        "theta_deg": theta,
        "outer_shortened_m": outer_short, "outer_full_m": outer_full,
        "outer_difference_dp": (outer_short - outer_full) / dp,
        "inner_shortened_m": inner_short, "inner_full_m": inner_full,
        "inner_difference_dp": (inner_short - inner_full) / dp,
    })


def plot(table: pd.DataFrame, diameter: float, path: Path) -> None:
    fig, ax = new_figure(6.0, 3.6)
    ax.plot(table.theta_deg, table.outer_full_m, "-", color="#D55E00", label="outer wall, full reaches")
    ax.plot(table.theta_deg, table.outer_shortened_m, "^", color="#D55E00", ms=4, label="outer wall, shortened")
    ax.plot(table.theta_deg, table.inner_full_m, "-", color="#0072B2", label="inner wall, full reaches")
    ax.plot(table.theta_deg, table.inner_shortened_m, "o", color="#0072B2", ms=4, label="inner wall, shortened")
    ax.axhline(diameter, color="0.4", lw=0.8, ls="--", label="crown")
    ax.set_xlabel("θ from the bend start [°]")
    ax.set_ylabel("steady mean surface elevation [m]")
    ax.legend(fontsize=7, loc="lower right")
    save_figure(fig, path.parent, path.stem, "shortened vs full scene")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results", help="results folder (default results)")
    parser.add_argument("--tolerance-dp", type=float, default=3.0, help="allowed wall difference in dp (default 3)")
    args = parser.parse_args(argv)
    if not (args.tolerance_dp > 0):
        parser.error(f"--tolerance-dp = {args.tolerance_dp!r} is out of range: allowed > 0")
    study = load_study(STUDY)
    result = sweep(study, args.out)
    print("\n".join(summary_lines(result)))
    runs = {spec.label: spec for spec in study.runs}
    folder = Path(args.out) / study.name
    datasets = {}
    for label, spec in runs.items():
        path = folder / "runs" / f"{spec.run_id}.nc"
        if not path.exists():
            print(f"run {label} ({spec.run_id}) did not complete; see {folder / 'logs'}", file=sys.stderr)
            return 1
        datasets[label] = read_run_file(path)
    for label, ds in datasets.items():
        print(f"{label:9s}  class {FLOW_CLASSES[int(ds['flow_class'])]:10s}  beta {float(ds['beta']):5.1f} deg  "
              f"gauge depth {float(ds['gauge_depth_mean']):.4f} m  steady from {float(ds['steady_from']):.2f} s  "
              f"wall time {float(ds.attrs['wall_time_s']):.0f} s")
    dp = runs["full"].config.numerics.dp
    diameter = runs["full"].config.scene.diameter
    ok = True
    for label in (name for name in runs if name != "full"):
        table = compare(datasets[label], datasets["full"], dp)
        table.to_csv(folder / f"comparison_{label}.csv", index=False)
        plot(table, diameter, folder / f"comparison_{label}.png")
        worst = {side: float(np.nanmax(np.abs(table[f"{side}_difference_dp"]))) for side in ("outer", "inner")}
        missing = {side: int(np.count_nonzero(~np.isfinite(table[f"{side}_difference_dp"]))) for side in worst}
        for side in ("outer", "inner"):
            print(f"{label} vs full, {side} wall: largest difference {worst[side]:.2f} dp over {len(table)} bend "
                  f"sections" + (f" ({missing[side]} without a steady value)" if missing[side] else ""))
        same_class = int(datasets[label]["flow_class"]) == int(datasets["full"]["flow_class"])
        passed = same_class and all(math.isfinite(w) and w <= args.tolerance_dp for w in worst.values())
        print(("PASS" if passed else "FAIL") + f" {label}: tolerance {args.tolerance_dp:g} dp, same flow class: "
              f"{same_class}; wrote {folder / f'comparison_{label}.csv'} and .png")
        ok = ok and passed
    return 0 if ok else 1

if __name__ == "__main__":
    sys.exit(main())
