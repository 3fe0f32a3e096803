"""The reference paper's 2D inflow test (section 1, Fig. 5): ``sphflow check inflow_2d``, tests/test_inflow_2d.py.

Three channels, delta_z = 1, 1.5 and 2 dp, each run and measured as a study's inflow run is
(sphflow.run.inflow_2d: bouncing, depths, the gap kept to the wall). The check saves the
particles when the front is half-way down the channel and at the end as
``inflow_snapshot_<offset>_early.npz`` and ``inflow_snapshot_<offset>.npz`` (x, z [m], kind
int8: 0 fluid, 1 wall, 2 buffer; delta_z_over_dp; time [s]) for the report's Fig. 5-style
picture.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..config import NumericsConfig, RunConfig, TimeConfig, validate
from ..memory import available_memory, check_memory
from ..report.figures import new_figure, save_figure
from ..run.inflow_2d import BOUNCE_SPEED_SHARE, InflowResult, simulate_inflow
from ..scenes.channel_2d import Channel2D

#: delta_z / dp of the test's three channels (the reference paper's Fig. 5 a1-a3).
OFFSETS_DP = (1.0, 1.5, 2.0)
CHANNEL_LENGTH = 0.3  # m
T_END = 0.25  # s
SAMPLE_INTERVAL = 0.01  # s


def inflow_config(offset_dp: float, dp: float = 0.0025, length: float = CHANNEL_LENGTH, t_end: float = T_END,
                  sample_interval: float = SAMPLE_INTERVAL) -> RunConfig:
    """One channel of the test: delta_z = offset_dp * dp, no artificial viscosity."""
    return RunConfig(scene=Channel2D(length=length, buffer_offset_dp=offset_dp),
                     numerics=NumericsConfig(dp=dp, alpha=0.0),
                     time=TimeConfig(t_end=t_end, output_interval=sample_interval))


def run_inflow_2d(offset_dp: float, dp: float = 0.0025, length: float = CHANNEL_LENGTH, t_end: float = T_END,
                  sample_interval: float = SAMPLE_INTERVAL) -> InflowResult:
    return simulate_inflow(inflow_config(offset_dp, dp, length, t_end, sample_interval))


def save_snapshots(result: InflowResult, folder) -> list[Path]:
    """The end snapshot as ``inflow_snapshot_<offset>.npz`` and, when the run got that far, the
    half-way one as ``inflow_snapshot_<offset>_early.npz`` (the report's two Fig. 5 rows)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for suffix, snap in (("_early", result.early_snapshot), ("", result.snapshot)):
        if snap:
            paths.append(folder / f"inflow_snapshot_{result.offset_dp:g}{suffix}.npz")
            np.savez_compressed(paths[-1], **snap)
    return paths


def plot_inflow(results: list[InflowResult], folder) -> list[Path]:
    """Fig. 5-style picture: the particles near the inflow for each delta_z."""
    fig, axes = new_figure(8, 2.2 * len(results), nrows=len(results), sharex=True, squeeze=False)
    colours = {0: "tab:blue", 1: "0.3", 2: "tab:orange"}
    for ax, res in zip(axes[:, 0], results):
        snap = res.snapshot
        for kind, colour in colours.items():
            sel = (snap["kind"] == kind) & (snap["x"] < 0.12) & (snap["x"] > -0.03)
            ax.scatter(snap["x"][sel], snap["z"][sel], s=2, c=colour, linewidths=0)
        ax.set_ylim(-0.01, 0.07)
        ax.set_aspect("equal")
        ax.set_ylabel("z [m]")
        ax.set_title(f"delta_z = {res.offset_dp:g} dp: {res.mean_bouncing:.1f} particles bouncing "
                     f"(v_z > {BOUNCE_SPEED_SHARE:g} V), t = {snap['time']:.2f} s", fontsize=9)
    axes[-1, 0].set_xlabel("x [m] (inflow section at x = 0; fluid blue, walls grey, buffer orange)")
    return save_figure(fig, Path(folder), "inflow_2d", "Particles near the inflow for each delta_z").files


def check_fits(dp: float) -> None:
    """The test's channels, run one after another, fit in this machine's memory (sphflow.memory)."""
    if not (dp > 0):
        raise ValueError(f"--dp = {dp!r} is out of range: allowed > 0 m")
    available = available_memory()
    for offset in OFFSETS_DP:
        check_memory(validate(inflow_config(offset, dp)), "sphflow check inflow_2d", available, parameter="--dp")


def check(out: Path, dp: float) -> None:
    """``sphflow check inflow_2d`` (and a pipeline's ``inflow_check_dp``): the three channels at
    spacing ``dp``, their picture and snapshots in ``out``; prints what each channel measured."""
    check_fits(dp)
    results = [run_inflow_2d(offset, dp=dp) for offset in OFFSETS_DP]
    paths = plot_inflow(results, out) + [p for r in results for p in save_snapshots(r, out)]
    print(f"2D inflow test (the paper's Fig. 5), dp = {dp} m, column 0.05 m at 2 m/s:")
    for r in results:
        depths = ", ".join(f"{d:.4f}" for d in r.mean_depths)
        print(f"  delta_z = {r.offset_dp:g} dp: {r.mean_bouncing:6.1f} particles bouncing (v_z > "
              f"{BOUNCE_SPEED_SHARE:g} V); depth at 1/4, 1/2, 3/4 of the channel {depths} m; "
              f"{r.wall_seconds:.0f} s")
    for p in paths:
        print(f"wrote {p}")
