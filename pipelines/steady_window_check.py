"""Would a shorter steady window, or an earlier earliest stop, stop the runs sooner with the same answers?

    python pipelines/steady_window_check.py [RUN_FILE ...] [--windows 0.1 0.15] [--transits 1.0]
                                            [--out results/steady_window]

Replays the steady-state detection of finished conduit runs (default: every run file under
results/*/runs/) with shorter windows, and with the runs' own window but an earliest stop of
fewer transits of the domain than the runner's 1.5 (sphflow.diagnostics.steady_replay: the
runner's own test and summary, on the probe record the run file keeps), and compares each
replay with the run as it was: when it would have stopped, its class, beta_crown and
beta_invert (in bend sections of 2.5 deg), xi and the gauge depth. A result "agrees" when the
class is the same, each angle within one section, and xi and the gauge depth within the run's
own noise: the difference between the results of the two windows that made up its steady
window, each averaged alone (for the gauge depth at least 0.1 dp, what the probe resolves).
Writes ``<out>/comparison.csv`` (a row per run and variant: window_s, transits) and prints a
summary per variant. Exit status 0 either way: this is a measurement, not a test.
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import sys
from pathlib import Path

import pandas as pd
import xarray as xr

from sphflow.diagnostics.steady_replay import replay, window_halves
from sphflow.scenes.steady_watch import TRANSITS_BEFORE_STEADY

SECTION_DEG = 2.5
#: Smallest gauge-depth difference counted as real, in dp.
GAUGE_RESOLUTION_DP = 0.1


def _angle_change(new: float, old: float) -> float:
    """Change in sections; 0 when both are missing, inf when only one is."""
    if math.isnan(new) and math.isnan(old):
        return 0.0
    if math.isnan(new) or math.isnan(old):
        return math.inf
    return (new - old) / SECTION_DEG


def compare_run(path: Path, windows: list[float], transits: list[float] = ()) -> list[dict]:
    with xr.open_dataset(path) as ds:
        ds.load()
    if "surface_elevation" not in ds.variables:
        return []  # not a conduit run (a 2D inflow run has no bend)
    parameters = json.loads(ds.attrs["parameters"])
    own_window = float(parameters["time"]["steady_window"])
    reference = replay(ds, own_window)
    halves = window_halves(ds)
    xi_noise = abs(halves[0].xi - halves[1].xi) if halves else math.nan
    # the gauge depth's two window means often agree to a micrometre (at 15 mm it moves in
    # steps of the lattice); 0.1 dp is what the probe can resolve (tests/test_section_probe.py)
    dp = float(parameters["numerics"]["dp"])
    gauge_noise = max(abs(halves[0].gauge_depth_mean - halves[1].gauge_depth_mean), GAUGE_RESOLUTION_DP * dp) \
        if halves else math.nan
    rows = []
    variants = [(window, TRANSITS_BEFORE_STEADY) for window in windows] + [(own_window, n) for n in transits]
    for window, n_transits in variants:
        r = replay(ds, window, None if n_transits == TRANSITS_BEFORE_STEADY else n_transits)
        rows.append({
            "run": f"{path.parent.parent.name}/{path.stem}", "dp_m": dp,
            "window_s": window, "own_window_s": own_window, "transits": n_transits,
            "steady": math.isfinite(reference.steady_from), "stop_s": r.stop, "own_stop_s": reference.stop,
            "saved_s": reference.stop - r.stop, "same_class": r.flow_class == reference.flow_class,
            "beta_crown_sections": _angle_change(r.beta_crown, reference.beta_crown),
            "beta_invert_sections": _angle_change(r.beta_invert, reference.beta_invert),
            "xi": r.xi, "own_xi": reference.xi, "xi_noise": xi_noise,
            "gauge_m": r.gauge_depth_mean, "own_gauge_m": reference.gauge_depth_mean, "gauge_noise_m": gauge_noise,
        })
    return rows


def agrees(row: dict) -> bool:
    def within(new, old, noise):
        if math.isnan(new) and math.isnan(old):
            return True
        return abs(new - old) <= noise if math.isfinite(noise) else new == old

    return (row["same_class"] and abs(row["beta_crown_sections"]) <= 1 and abs(row["beta_invert_sections"]) <= 1
            and within(row["xi"], row["own_xi"], row["xi_noise"])
            and within(row["gauge_m"], row["own_gauge_m"], row["gauge_noise_m"]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="*", type=Path, help="run files (default: results/*/runs/*.nc)")
    parser.add_argument("--windows", nargs="+", type=float, default=[0.1, 0.15], help="window lengths [s]")
    parser.add_argument("--transits", nargs="*", type=float, default=[],
                        help=f"earliest stops to replay, in transits of the domain (the runner's: "
                             f"{TRANSITS_BEFORE_STEADY:g}), each with the run's own window")
    parser.add_argument("--out", type=Path, default=Path("results") / "steady_window")
    args = parser.parse_args(argv)
    bad = [w for w in args.windows if not (w > 0 and math.isfinite(w))]
    if bad:
        parser.error(f"--windows {bad[0]!r} is out of range: allowed > 0 s")
    bad = [n for n in args.transits if not (0 <= n <= TRANSITS_BEFORE_STEADY)]
    if bad:
        parser.error(f"--transits {bad[0]!r} is out of range: allowed [0, {TRANSITS_BEFORE_STEADY:g}] "
                     "(a later earliest stop cannot be replayed past a run's recorded stop)")
    paths = args.runs or [Path(p) for p in sorted(glob.glob("results/*/runs/*.nc"))]
    unique = {}
    for path in paths:  # a run kept by two studies (same run_id) counts once
        unique.setdefault(path.stem, path)
    paths = list(unique.values())
    rows = [row for path in paths for row in compare_run(path, args.windows, args.transits)]
    if not rows:
        print("no conduit run files to compare", file=sys.stderr)
        return 1
    table = pd.DataFrame(rows)
    table["agrees"] = [agrees(row) for row in rows]
    args.out.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out / "comparison.csv", index=False, float_format="%.6g")
    steady = table[table["steady"]]
    for (window, n_transits), part in steady.groupby(["window_s", "transits"]):
        print(f"window {window:g} s, earliest stop {n_transits:g} transits, against the runs' own: "
              f"{int(part['agrees'].sum())} of {len(part)} steady runs "
              f"agree (class, angles within 1 section, xi and gauge within their noise); same class in "
              f"{int(part['same_class'].sum())}; simulated time saved: median {part['saved_s'].median():.3g} s, "
              f"{(part['saved_s'] / part['own_stop_s']).median():.0%} of the run")
    print(f"per run: {args.out / 'comparison.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
