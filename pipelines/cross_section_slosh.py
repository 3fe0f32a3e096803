"""The bend seen from inside one cross-section: does the inviscid flow close the wetted perimeter?

    python pipelines/cross_section_slosh.py [--dp 0.0045 0.002 0.001] [--out results/cross_section_slosh]

A plug flow at V0 entering a bend of radius R is, in its own cross-section, water at rest on
which the bend's centrifugal acceleration V0^2 / R starts to act towards the outer wall; the
time t since the bend start stands for the bend angle theta = V0 t / R. This script runs that
2D problem with the solver of the 3D runs: the pipe's cross-section (the wall rings and the
prefilled water column of the conduit scenes, at the calibration case's D, R, h0 and Q and its
numerics: alpha = 0, Shepard filter every 35 steps, c0 = 30 m/s, Courant 0.3) under gravity plus
-V0^2 / R along eta (eta > 0 towards the bend centre). Every 2.5 deg of theta it records the
water's elevation at the outer and inner wall and the wall band's largest dry arc, by the rules
of the 3D section probes (sphflow.diagnostics.sections: the band is the fluid within 2 dp of
the wall). In 2D a section holds one particle slice where a 3D probe's band holds two, so a gap
between wall-band particles reads larger here by up to a spacing.

What it leaves out: the flow's change along the bend (the standing waves of a supercritical
bend come from the walls' deflecting the flow, not from a uniform acceleration), the variation
of the centrifugal acceleration across the section, and the streamwise velocity's variation.
So it is not a model of the bend's flow; it asks whether, with those left out, the inviscid
cross-section flow closes its perimeter within the bend at a spacing far below the 3D runs'.

Writes ``<out>/slosh.csv`` (dp, theta, both walls' elevation, dry arc) and ``<out>/slosh.png``
and prints the table. Costs seconds at 4.5 mm and about 2 minutes at 1 mm on one core.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from sphflow.diagnostics.sections import WALL_BAND_DP, largest_dry_arc
from sphflow.hydraulics.section import flow_area
from sphflow.scenefile import load_scene_file
from sphflow.scenes.base import wall_layers
from sphflow.scenes.pipe_geometry import wall_ring, water_column
from sphflow.sph.eos import hydrostatic_density
from sphflow.sph.simulation import Simulation
from sphflow.sph.state import FLUID, WALL, ParticleState

SCENE = Path(__file__).resolve().parents[1] / "studies" / "scenes" / "calibration_helical.toml"
SECTION_DEG = 2.5


def cross_section(config) -> tuple[Simulation, float, float]:
    """The 2D cross-section at rest, its body force on; returns (simulation, V0, R)."""
    scene, fluid, dp = config.scene, config.fluid, config.numerics.dp
    D, R = scene.diameter, scene.bend_radius
    h0 = scene.h0_over_D * D
    discharge = scene.froude * math.sqrt(fluid.gravity * D * h0**4)
    v0 = discharge / flow_area(h0, D)
    walls = wall_ring(D, dp, wall_layers(config.numerics.coef_h))
    water = water_column(D, dp, h0, dp)  # the ordinary lattice: fluid dp from the first wall ring
    points = np.concatenate([water, walls])
    kind = np.concatenate([np.full(len(water), FLUID, np.int8), np.full(len(walls), WALL, np.int8)])
    rho = hydrostatic_density(np.maximum(h0 - points[:, 1], 0.0), fluid.rho0, fluid.tait_b, fluid.gamma,
                              fluid.gravity)
    state = ParticleState(points[:, 0], 0.0, points[:, 1], 0.0, 0.0, 0.0, rho, fluid.rho0 * dp * dp, kind)
    pad = 3 * dp * wall_layers(config.numerics.coef_h)
    sim = Simulation(state, (-0.5 * D - pad, 0.0, -pad), (0.5 * D + pad, 0.0, D + pad), 2, fluid, config.numerics,
                     body_force=(-v0 * v0 / R, 0.0, -fluid.gravity))
    return sim, v0, R


def wall_record(sim: Simulation, D: float, dp: float) -> tuple[float, float, float]:
    """(outer, inner elevation [m], largest dry arc [m]) of the section, as sections.SectionProbe."""
    s = sim.state
    fluid = s.kind[: s.n_active] == FLUID
    eta, zeta = s.x[: s.n_active][fluid], s.z[: s.n_active][fluid]
    band = np.hypot(eta, zeta - 0.5 * D) >= 0.5 * D - WALL_BAND_DP * dp
    outer = zeta[band & (eta < 0)].max() + 0.5 * dp if np.any(band & (eta < 0)) else math.nan
    inner = zeta[band & (eta > 0)].max() + 0.5 * dp if np.any(band & (eta > 0)) else math.nan
    arc = largest_dry_arc(np.arctan2(eta[band], 0.5 * D - zeta[band])) * 0.5 * D
    return outer, inner, arc


def slosh(dp: float, theta_end_deg: float) -> pd.DataFrame:
    config = load_scene_file(SCENE, {"numerics.dp": dp})
    sim, v0, R = cross_section(config)
    deg_per_s = math.degrees(v0 / R)
    rows, next_deg = [], SECTION_DEG
    while next_deg <= theta_end_deg + 1e-9:
        sim.run(next_deg / deg_per_s)
        outer, inner, arc = wall_record(sim, config.scene.diameter, dp)
        rows.append({"dp_mm": dp * 1000, "theta_deg": next_deg, "outer_elevation_m": outer,
                     "inner_elevation_m": inner, "dry_arc_mm": arc * 1000, "V0_m_s": v0})
        next_deg += SECTION_DEG
    return pd.DataFrame(rows)


def draw(table: pd.DataFrame, diameter: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_arc, ax_wall) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for dp_mm, rows in table.groupby("dp_mm"):
        ax_arc.plot(rows.theta_deg, rows.dry_arc_mm, marker="o", ms=3, label=f"Δp0 = {dp_mm:g} mm")
        line = ax_wall.plot(rows.theta_deg, rows.outer_elevation_m, marker="^", ms=3, label=f"outer, {dp_mm:g} mm")
        ax_wall.plot(rows.theta_deg, rows.inner_elevation_m, marker="o", ms=3, ls="--", color=line[0].get_color(),
                     label=f"inner, {dp_mm:g} mm")
    for ax in (ax_arc, ax_wall):
        ax.axvline(22.5, color="grey", lw=0.8, ls=":")
        ax.set_xlabel("θ = V0 t / R [°]")
        ax.grid(alpha=0.3)
    ax_arc.set_ylabel("largest dry arc of the wall band [mm]")
    ax_arc.set_title("perimeter closed: arc ≤ 2 Δp0", fontsize=9)
    ax_wall.axhline(diameter, color="k", lw=0.8, ls="--")
    ax_wall.set_ylabel("water elevation at the wall [m]")
    ax_arc.legend(fontsize=8)
    ax_wall.legend(fontsize=7, ncol=2)
    fig.suptitle("The bend's cross-section under V0²/R from t = 0 (2D; the dotted line: the measured β = 22.5°)",
                 fontsize=10)
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dp", type=float, nargs="+", default=[0.0045, 0.002, 0.001],
                        help="particle spacings [m] (default 0.0045 0.002 0.001)")
    parser.add_argument("--theta-end", type=float, default=45.0, help="bend angle to run to [deg] (default 45)")
    parser.add_argument("--out", type=Path, default=Path("results/cross_section_slosh"))
    args = parser.parse_args(argv)
    config = load_scene_file(SCENE)
    for dp in args.dp:
        if not 0.0 < dp <= config.scene.diameter / 8:
            parser.error(f"--dp {dp!r} is out of range: allowed > 0 and <= D/8 = {config.scene.diameter / 8:g} m")
    if not 0.0 < args.theta_end <= 360.0:
        parser.error(f"--theta-end {args.theta_end!r} is out of range: allowed > 0 and <= 360 deg")
    args.out.mkdir(parents=True, exist_ok=True)
    tables = []
    for dp in args.dp:
        started = time.perf_counter()
        tables.append(slosh(dp, args.theta_end))
        print(f"dp = {dp * 1000:g} mm: {time.perf_counter() - started:.0f} s", file=sys.stderr)
    table = pd.concat(tables, ignore_index=True)
    table.to_csv(args.out / "slosh.csv", index=False, float_format="%.5g")
    draw(table, config.scene.diameter, args.out / "slosh.png")
    wide = table.pivot(index="theta_deg", columns="dp_mm", values="dry_arc_mm").round(0)
    print(f"largest dry arc [mm] against theta, V0 = {table.V0_m_s.iloc[0]:.3f} m/s:")
    print(wide.to_string())
    print(f"wrote {args.out / 'slosh.csv'} and {args.out / 'slosh.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
