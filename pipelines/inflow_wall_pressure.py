"""How far is the pressure next to the wall from hydrostatic, in the buffer column and past it?

    python pipelines/inflow_wall_pressure.py [--dp 0.01] [--t-end 0.9]

A lead for issue 17 item 3 (the standing cross-wave of the approach flow): the buffer column's
particles carry a fixed hydrostatic density and do not feel the walls, and the fluid they become
does. This runs the straight pipe of tests/test_straight_pipe.py (the calibration inflow, the
column at V0, alpha = 0; 0.5 m long, the gauge 0.2 m before its end) and, every 0.05 s from
t = 0.5 s, bins the particles below the top three rows by their distance from the first wall
layer and prints, per bin, the mean and median of rho / rho_hydrostatic - 1 (hydrostatic below
the group's own highest particle + dp/2) and the same as a pressure head in dp (c0^2 (rho /
rho_h - 1) / g, the linearised Tait equation). Three groups: the buffer's last 3 cm, the
fluid 0-0.1 m past the inflow section, and 0.15-0.3 m past it. A measurement, not a test:
exit status 0.
"""

from __future__ import annotations

import argparse
import collections

import numpy as np

from sphflow.api import build_simulation
from sphflow.config import NumericsConfig, RunConfig, TimeConfig
from sphflow.scenes import StraightPipe
from sphflow.sph.eos import hydrostatic_density
from sphflow.sph.state import BUFFER, FLUID

#: Bin edges of the distance from the first wall layer, in dp.
BINS_DP = (1.0, 1.4, 1.7, 2.0, 2.5, 3.0, 4.0, 8.0)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dp", type=float, default=0.01, help="particle spacing [m] (default 0.01)")
    parser.add_argument("--t-end", type=float, default=0.9, help="simulated time [s] (default 0.9)")
    args = parser.parse_args(argv)
    if not args.t_end > 0.5:
        parser.error(f"--t-end = {args.t_end!r} is out of range: allowed > 0.5 (the samples start at 0.5 s)")
    dp = args.dp
    scene = StraightPipe(length=0.5, gauge_distance=0.2, match_gauge=False)
    config = RunConfig(scene=scene, numerics=NumericsConfig(dp=dp, alpha=0.0),
                       time=TimeConfig(t_end=args.t_end, stop_when_steady=False))
    sim, setup = build_simulation(config)
    fluid, line, radius = config.fluid, setup.facts.centreline, 0.5 * scene.diameter
    rows = collections.defaultdict(list)

    def sample(s):
        if s.time < 0.5:
            return
        state, n = s.state, s.state.n_active
        kind = state.kind[:n]
        along, eta, zeta = line.locate(state.x[:n], state.y[:n], state.z[:n])
        from_wall = (radius + 0.5 * dp - np.hypot(eta, zeta - radius)) / dp
        past = along - line.s_inflow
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

    sim.run(args.t_end, sample=sample, sample_interval=0.05)
    head_per_unit = fluid.sound_speed**2 / fluid.gravity / dp
    for (name, low, high), values in rows.items():
        a = np.array(values)
        print(f"{name:34s} {low:.1f}-{high:.1f} dp from the wall: {a[:, 0].mean():5.0f} particles, rho/rho_h - 1 "
              f"mean {a[:, 1].mean():+.2e} median {a[:, 2].mean():+.2e} = {a[:, 1].mean() * head_per_unit:+.2f} dp of head")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
