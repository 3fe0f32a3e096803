"""3D dam break against a square column: the standard DualSPHysics example, used by ``sphflow bench``.

Tank 1.6 x 0.67 x 0.4 m (open top); water column 0.4 x 0.67 x 0.3 m at x = 0; a column of
0.12 x 0.12 x 0.45 m with its corner at x = 0.9, y = 0.24. Lengths are rounded to whole
particle spacings.

``copies`` K > 1 puts K identical tanks one after another along x, each with its own walls
and a gap of 2h between them, so that no particle sees another tank. K copies have exactly K
times the particles of every kind and the same neighbours per particle: what ``sphflow bench
--scaling K`` needs to measure the code's own cost growth with the particle count. Along x,
the tank's long axis, the cell grid keeps the orientation it has for one tank (layers across
x, see sph.neighbours), so K copies differ from one only in size. Side by side along y they
made y the longest axis and the grid turned its layers along y, which on this scene costs
about 25% more per pair even for one tank (measured with the layers forced), and the
comparison mixed orientation with size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..config import RunConfig, check_range, out_of_range
from .base import (SceneSetup, build_state, check_dims, check_positive, check_resolved, inside_box, lattice,
                   open_tank_walls, wall_layers)


@dataclass(frozen=True)
class ObstacleFacts:
    """What a built obstacle dam break tells the benchmark."""

    fluid_particles: int
    """Fluid particles of all copies together."""


@dataclass(frozen=True)
class DamBreakObstacle:
    name: ClassVar[str] = "dam_break_obstacle"
    dims: int = 3
    tank: tuple = (1.6, 0.67, 0.4)
    water: tuple = (0.4, 0.67, 0.3)
    obstacle_corner: tuple = (0.9, 0.24)
    obstacle_size: tuple = (0.12, 0.12, 0.45)
    copies: int = 1
    """Identical tanks one after another along x (see the module docstring)."""

    def validate(self, config: RunConfig) -> None:
        check_dims(self.name, self.dims, (3,))
        check_range("scene.copies", self.copies, lambda v: v >= 1, "an integer >= 1", integer=True)
        dp = config.numerics.dp
        for key, length in (("tank", 3), ("water", 3), ("obstacle_size", 3), ("obstacle_corner", 2)):
            value = getattr(self, key)
            if not isinstance(value, (tuple, list)) or len(value) != length:
                raise out_of_range(f"scene.{key}", value, f"{length} lengths in m")
            for k, v in enumerate(value):
                if key == "obstacle_corner":
                    check_range(f"scene.{key}[{k}]", v, None, "a finite number (m)")
                else:
                    check_positive(f"scene.{key}[{k}]", v)
                    check_resolved(f"scene.{key}[{k}]", v, dp, cells=2)

    def max_flow_speed(self, config: RunConfig) -> float:
        return math.sqrt(2.0 * config.fluid.gravity * self.water[2])

    def build(self, config: RunConfig) -> SceneSetup[ObstacleFacts]:
        dp = config.numerics.dp
        layers = wall_layers(config.numerics.coef_h)
        tank = np.array(self.tank, dtype=float)
        fluid = lattice((0, 0, 0), self.water, dp, 3)
        walls = open_tank_walls((0, 0, 0), tank, dp, layers, 3)
        ox, oy = self.obstacle_corner
        sx, sy, sz = self.obstacle_size
        # The obstacle is a solid block of wall particles on the same lattice as the tank.
        grid = lattice((0, 0, 0), (tank[0], tank[1], sz), dp, 3)
        block = grid[inside_box(grid, (ox, oy, -1.0), (ox + sx, oy + sy, sz), 3)]
        solid = np.concatenate([walls, block])
        # Each copy is the first one moved along x by its walls' extent plus a gap of 2h.
        pitch = solid[:, 0].max() - solid[:, 0].min() + dp + 2.0 * config.numerics.h
        shifts = [np.array([k * pitch, 0.0, 0.0]) for k in range(self.copies)]
        state = build_state(config, np.concatenate([fluid + s for s in shifts]),
                            np.concatenate([solid + s for s in shifts]), free_surface_z=self.water[2])
        pad = (layers + 1) * dp
        lo = (-pad, -pad, -pad)
        hi = ((self.copies - 1) * pitch + tank[0] + pad, tank[1] + pad, 2.0 * tank[2])
        return SceneSetup(state, lo, hi, 3, ObstacleFacts(fluid_particles=len(fluid) * self.copies))
