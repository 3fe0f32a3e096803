"""The hydrostatic tank: ``sphflow check hydrostatic`` and tests/test_hydrostatic.py.

A water column settles in an open tank (2D or 3D); its pressure is compared with the exact
rho0 g (H - z), and the particles are counted so that none is lost or crosses a wall.
:func:`run_hydrostatic_tank` returns the comparison as plain data, :func:`check` writes it
(CSV, resolved config, a picture) and prints it.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..api import build_simulation
from ..config import NumericsConfig, RunConfig, TimeConfig, to_dict
from ..report.figures import new_figure, save_figure
from ..scenes import HydrostaticTank
from ..sph.eos import tait_pressure
from ..sph.state import FLUID


@dataclass
class HydrostaticResult:
    config: RunConfig
    mean_relative_error: float  # over fluid in the lower half of the column
    fluid_before: int
    fluid_after: int
    mass_before: float
    mass_after: float
    crossed_walls: int
    max_speed: float
    z: np.ndarray
    pressure: np.ndarray
    pressure_exact: np.ndarray


def run_hydrostatic_tank(dims: int = 2, dp: float = 0.004, t_end: float = 0.5, alpha: float = 0.1) -> HydrostaticResult:
    """Settle a hydrostatic column and compare its pressure with rho0 g (H - z)."""
    scene = HydrostaticTank(dims=dims)
    config = RunConfig(scene=scene, numerics=NumericsConfig(dp=dp, alpha=alpha),
                       time=TimeConfig(t_end=t_end, output_interval=t_end))
    sim, _ = build_simulation(config)
    st = sim.state

    def fluid_mask():
        return st.kind[: st.n_active] == FLUID

    fluid_before = int(fluid_mask().sum())
    mass_before = float(st.mass[: st.n_active][fluid_mask()].sum())
    sim.run(t_end)
    m = fluid_mask()
    x, y, z = (a[: st.n_active][m] for a in (st.x, st.y, st.z))
    f = config.fluid
    pressure = tait_pressure(st.rho[: st.n_active][m], f.rho0, f.tait_b, f.gamma)
    exact = f.rho0 * f.gravity * (scene.water_depth - z)
    lower = z < 0.5 * scene.water_depth
    inside = (x > 0) & (x < scene.width) & (z > 0)
    if dims == 3:
        inside &= (y > 0) & (y < scene.breadth)
    speed = np.sqrt(sum(a[: st.n_active][m] ** 2 for a in (st.vx, st.vy, st.vz)))
    return HydrostaticResult(
        config=config,
        mean_relative_error=float(np.mean(np.abs(pressure[lower] - exact[lower]) / exact[lower])),
        fluid_before=fluid_before, fluid_after=int(m.sum()),
        mass_before=mass_before, mass_after=float(st.mass[: st.n_active][m].sum()),
        crossed_walls=int((~inside).sum()), max_speed=float(speed.max()),
        z=z, pressure=pressure, pressure_exact=exact,
    )


def write_hydrostatic_report(result: HydrostaticResult, out_dir: Path) -> list[Path]:
    """CSV of pressure against depth, the resolved config, and a PNG/SVG picture."""
    out_dir.mkdir(parents=True, exist_ok=True)
    table = pd.DataFrame({"z_m": result.z, "pressure_pa": result.pressure, "pressure_exact_pa": result.pressure_exact})
    paths = [out_dir / "pressure.csv", out_dir / "config.json"]
    table.sort_values("z_m").to_csv(paths[0], index=False)
    paths[1].write_text(json.dumps(to_dict(result.config), indent=2, sort_keys=True))
    fig, ax = new_figure(4.5, 4)
    ax.plot(result.pressure, result.z, ".", ms=2, label="sphflow (fluid particles)")
    order = np.argsort(result.z)
    ax.plot(result.pressure_exact[order], result.z[order], "k-", label=r"$\rho_0 g (H - z)$")
    ax.set_xlabel("pressure [Pa]")
    ax.set_ylabel("z [m]")
    ax.set_title(f"hydrostatic tank: mean error {result.mean_relative_error:.1%} (lower half)")
    ax.legend()
    return paths + save_figure(fig, out_dir, "pressure", "Pressure against height in the settled tank").files


def check(out: Path, dims: int) -> None:
    """``sphflow check hydrostatic``: settle the tank, write its pressure profile in ``out``, print
    the error and the particle counts."""
    result = run_hydrostatic_tank(dims=dims)
    paths = write_hydrostatic_report(result, out)
    print(f"hydrostatic tank {dims}D: mean relative pressure error in the lower half "
          f"{result.mean_relative_error:.2%}; fluid particles {result.fluid_before} -> {result.fluid_after}; "
          f"crossed walls {result.crossed_walls}")
    for p in paths:
        print(f"wrote {p}")
