"""How far is the pressure next to the wall from hydrostatic, in the buffer column and past it,
and how far from the wall does the water stand and move as it leaves the column?

    python pipelines/inflow_wall_pressure.py [--dp 0.01] [--t-end 0.9] [--offset-dp 1.0]

A lead for issue 17 item 3 (the standing cross-wave of the approach flow): the buffer column's
particles carry a fixed hydrostatic density and do not feel the walls, and the fluid they become
does. This runs the straight pipe of tests/test_straight_pipe.py (the calibration inflow, the
column at V0, alpha = 0; 0.5 m long, the gauge 0.2 m before its end) and, every 0.05 s from
t = 0.5 s, bins the particles below the top three rows by their distance from the first wall
layer and prints, per bin, the mean and median of rho / rho_hydrostatic - 1 (hydrostatic below
the group's own highest particle + dp/2) and the same as a pressure head in dp (c0^2 (rho /
rho_h - 1) / g, the linearised Tait equation). Three groups: the buffer's last 3 cm, the
fluid 0-0.1 m past the inflow section, and 0.15-0.3 m past it.

Printed first, a table follows the water along the pipe, in reaches from the buffer's last 5 cm to
0.35 m past the inflow section, over samples every 0.05 s from t = 0.05 s: the median distance
of the water within 2.2 dp of the first wall layer from it (the gap the buffer column leaves,
then the one the walls keep), that water's mean speed towards the wall, and the first wall
layer's pressure head above hydrostatic (median, in dp). ``--offset-dp`` sets the column's
delta_z (docs/method.md compares 1.5 and 1.0). A measurement, not a test: exit status 0.
"""

from __future__ import annotations

import argparse
import collections

import numpy as np

from sphflow.api import build_simulation
from sphflow.config import NumericsConfig, RunConfig, TimeConfig
from sphflow.scenes import StraightPipe
from sphflow.sph.eos import hydrostatic_density
from sphflow.sph.state import BUFFER, FLUID, WALL

#: Bin edges of the distance from the first wall layer, in dp.
BINS_DP = (1.0, 1.4, 1.7, 2.0, 2.5, 3.0, 4.0, 8.0)
#: Reaches along the pipe, from the inflow section [m] (negative: in the buffer column).
REACHES_M = ((-0.05, 0.0), (0.0, 0.025), (0.025, 0.05), (0.05, 0.1), (0.1, 0.2), (0.2, 0.35))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dp", type=float, default=0.01, help="particle spacing [m] (default 0.01)")
    parser.add_argument("--t-end", type=float, default=0.9, help="simulated time [s] (default 0.9)")
    parser.add_argument("--offset-dp", type=float, default=None,
                        help="the buffer column's delta_z in dp (default: the scene's)")
    args = parser.parse_args(argv)
    if not args.t_end > 0.5:
        parser.error(f"--t-end = {args.t_end!r} is out of range: allowed > 0.5 (the samples start at 0.5 s)")
    dp = args.dp
    offset = {} if args.offset_dp is None else {"buffer_offset_dp": args.offset_dp}
    scene = StraightPipe(length=0.5, gauge_distance=0.2, match_gauge=False, **offset)
    config = RunConfig(scene=scene, numerics=NumericsConfig(dp=dp, alpha=0.0),
                       time=TimeConfig(t_end=args.t_end, stop_when_steady=False))
    sim, setup = build_simulation(config)
    fluid, line, radius = config.fluid, setup.facts.centreline, 0.5 * scene.diameter
    h0 = scene.h0_over_D * scene.diameter
    head_per_unit = fluid.sound_speed**2 / fluid.gravity / dp  # dp of head per unit of rho / rho_h - 1
    rows = collections.defaultdict(list)
    reaches = collections.defaultdict(list)

    def sample(s):
        state, n = s.state, s.state.n_active
        kind = state.kind[:n]
        along, eta, zeta = line.locate(state.x[:n], state.y[:n], state.z[:n])
        r = np.hypot(eta, zeta - radius)
        from_wall = (radius + 0.5 * dp - r) / dp
        past = along - line.s_inflow
        if s.time > 0.01:
            follow_reaches(state, kind, past, eta, zeta, r, from_wall)
        if s.time < 0.5:
            return
        groups = {"buffer, last 3 cm": (kind == BUFFER) & (past > -0.03),
                  "fluid 0-0.1 m past the inflow": (kind == FLUID) & (past > 0.0) & (past < 0.1),
                  "fluid 0.15-0.3 m past the inflow": (kind == FLUID) & (past > 0.15) & (past < 0.3)}
        for name, chosen in groups.items():
            top = np.max(zeta[chosen]) + 0.5 * dp
            deviation = state.rho[:n] / hydrostatic_density(top - zeta, fluid.rho0, fluid.tait_b, fluid.gamma,
                                                            fluid.gravity) - 1.0
            for low, high in zip(BINS_DP[:-1], BINS_DP[1:]):
                m = chosen & (from_wall >= low) & (from_wall < high) & (zeta < top - 3 * dp)
                if m.any():
                    rows[(name, low, high)].append((m.sum(), deviation[m].mean(), np.median(deviation[m])))

    def follow_reaches(state, kind, past, eta, zeta, r, from_wall):
        n = len(kind)
        below = zeta < h0 - 2 * dp
        water = ((kind == FLUID) | (kind == BUFFER)) & (from_wall < 2.2) & below
        towards_wall = (state.vy[:n] * eta + state.vz[:n] * (zeta - radius)) / np.maximum(r, 1e-12)
        head = (state.rho[:n] / fluid.rho0 - 1.0) * head_per_unit - (h0 - zeta) / dp
        first_layer = (kind == WALL) & (r - radius < dp) & below
        for low, high in REACHES_M:
            here = (past >= low) & (past < high)
            w, f = water & here, first_layer & here
            if w.any() and f.any():
                reaches[(low, high)].append((np.median(from_wall[w]), towards_wall[w].mean(), np.median(head[f])))

    sim.run(args.t_end, sample=sample, sample_interval=0.05)
    print(f"delta_z = {scene.buffer_offset_dp} dp, dp = {dp} m; reaches past the inflow section, time means:")
    for (low, high), values in reaches.items():
        a = np.array(values)
        print(f"  {low:+.3f} to {high:+.3f} m: near-wall water {a[:, 0].mean():.2f} dp from the first wall layer, "
              f"{a[:, 1].mean():+.3f} m/s towards it (samples {a[:, 1].min():+.3f} to {a[:, 1].max():+.3f}); "
              f"first wall layer {a[:, 2].mean():+.1f} dp of head above hydrostatic")
    for (name, low, high), values in rows.items():
        a = np.array(values)
        print(f"{name:34s} {low:.1f}-{high:.1f} dp from the wall: {a[:, 0].mean():5.0f} particles, rho/rho_h - 1 "
              f"mean {a[:, 1].mean():+.2e} median {a[:, 2].mean():+.2e} = {a[:, 1].mean() * head_per_unit:+.2f} dp of head")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
