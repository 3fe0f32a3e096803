"""2D dam break of Koshizuka & Oka (1996): a column L x 2L at one end of a dry tank 4L long.

Reference: surge-front position Z = x_front/L against T = t sqrt(2 g / L), measured by
Koshizuka & Oka (sphflow/data/reference/dam_break_koshizuka_oka_1996.csv).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from ..config import RunConfig, check_range
from .base import SceneSetup, build_state, check_dims, check_positive, check_resolved, lattice, open_tank_walls, wall_layers


@dataclass(frozen=True)
class DamBreakFacts:
    """What a built dam break tells its check."""

    column_width: float
    """L: width of the water column [m]."""
    column_height: float
    """Height of the water column [m]."""
    tank_length: float
    """Inner length of the tank [m]."""


@dataclass(frozen=True)
class DamBreak2D:
    name: ClassVar[str] = "dam_break_2d"
    dims: int = 2
    column_width: float = 0.146
    """L: width of the water column [m] (Koshizuka & Oka: 0.146 m)."""
    column_height_ratio: float = 2.0
    """Column height / L."""
    tank_length_ratio: float = 4.0
    """Tank length / L."""
    tank_height_ratio: float = 3.0
    """Wall height / L (open top)."""

    def validate(self, config: RunConfig) -> None:
        check_dims(self.name, self.dims, (2,))
        check_positive("scene.column_width", self.column_width)
        check_resolved("scene.column_width", self.column_width, config.numerics.dp)
        for key in ("column_height_ratio", "tank_length_ratio", "tank_height_ratio"):
            check_positive(f"scene.{key}", getattr(self, key), unit="")
        check_range("scene.tank_length_ratio", self.tank_length_ratio, lambda v: v > 1.0, "> 1")

    def max_flow_speed(self, config: RunConfig) -> float:
        """Free-fall speed sqrt(2 g H) from the top of the column."""
        return math.sqrt(2.0 * config.fluid.gravity * self.column_width * self.column_height_ratio)

    def build(self, config: RunConfig) -> SceneSetup[DamBreakFacts]:
        dp = config.numerics.dp
        L = self.column_width
        H = L * self.column_height_ratio
        length, top = L * self.tank_length_ratio, L * self.tank_height_ratio
        layers = wall_layers(config.numerics.coef_h)
        fluid = lattice((0, 0, 0), (L, 0, H), dp, 2)
        walls = open_tank_walls((0, 0, 0), (length, 0, top), dp, layers, 2)
        state = build_state(config, fluid, walls, free_surface_z=H)
        pad = (layers + 1) * dp
        return SceneSetup(state, (-pad, -dp, -pad), (length + pad, dp, top + H), 2, DamBreakFacts(L, H, length))
