"""Hydrostatic tank: a water column at rest in an open tank (verification scene, 2D or 3D).

Exact solution: P = rho0 g (H - z) with H the free-surface level, velocity zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..config import RunConfig, check_range
from .base import SceneSetup, build_state, check_dims, check_positive, check_resolved, lattice, open_tank_walls, wall_layers


@dataclass(frozen=True)
class TankFacts:
    """What a built hydrostatic tank tells its check."""

    free_surface_z: float
    """Level of the water surface at rest [m]."""
    inner_hi: tuple[float, float, float]
    """Upper corner of the tank's inside (x, y, rim z) [m]; the lower corner is the origin."""


@dataclass(frozen=True)
class HydrostaticTank:
    name: ClassVar[str] = "hydrostatic_tank"
    dims: int = 2
    """2 (x-z plane) or 3."""
    width: float = 0.1
    """Inner tank length along x [m]."""
    breadth: float = 0.1
    """Inner tank width along y [m] (3D only)."""
    water_depth: float = 0.1
    """Initial water depth H [m]."""
    freeboard: float = 0.02
    """Wall height above the water [m]."""

    def validate(self, config: RunConfig) -> None:
        check_dims(self.name, self.dims)
        dp = config.numerics.dp
        for key in ("width", "water_depth") + (("breadth",) if self.dims == 3 else ()):
            check_positive(f"scene.{key}", getattr(self, key))
            check_resolved(f"scene.{key}", getattr(self, key), dp)
        check_range("scene.freeboard", self.freeboard, lambda v: v >= 0, "finite and >= 0 m")

    def max_flow_speed(self, config: RunConfig) -> float:
        """Long-wave celerity sqrt(g H): the fastest motion a settling column can have."""
        return math.sqrt(config.fluid.gravity * self.water_depth)

    def build(self, config: RunConfig) -> SceneSetup[TankFacts]:
        dp = config.numerics.dp
        layers = wall_layers(config.numerics.coef_h)
        breadth = self.breadth if self.dims == 3 else 0.0
        fluid = lattice((0, 0, 0), (self.width, breadth, self.water_depth), dp, self.dims)
        top = self.water_depth + self.freeboard
        walls = open_tank_walls((0, 0, 0), (self.width, breadth, top), dp, layers, self.dims)
        state = build_state(config, fluid, walls, free_surface_z=self.water_depth)
        pad = (layers + 1) * dp
        lo = (-pad, -pad if self.dims == 3 else -dp, -pad)
        hi = (self.width + pad, breadth + pad if self.dims == 3 else dp, top + self.water_depth)
        return SceneSetup(state, lo, hi, self.dims, TankFacts(self.water_depth, (self.width, breadth, top)))
