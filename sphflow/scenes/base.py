"""What every scene builder returns, and lattice helpers for filling boxes with particles.

Particles sit at the centres of a cubic lattice of spacing dp. A solid surface lies halfway
between its first wall layer and the first fluid layer, so a fluid box [lo, hi] holds exactly
(hi - lo)/dp particles per axis and fluid and walls start dp apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Generic, TypeVar

import numpy as np

from ..config import ConfigError, RunConfig, check_range
from ..sph.eos import hydrostatic_density
from ..sph.state import FLUID, WALL, ParticleState


Facts = TypeVar("Facts")


@dataclass
class SceneSetup(Generic[Facts]):
    """A built scene: particles, the domain box, the dimension, and what the run and the
    diagnostics need to know about it: ``facts``, one dataclass per scene family (a conduit's
    sphflow.scenes.conduit_facts.ConduitFacts, the 2D channel's ChannelFacts, ...)."""

    state: ParticleState
    domain_lo: tuple[float, float, float]
    domain_hi: tuple[float, float, float]
    dims: int
    facts: Facts
    hooks: list = field(default_factory=list)
    """Post-step callables (open boundaries), run in order after every step."""


def wall_layers(coef_h: float) -> int:
    """Layers of wall particles needed so that fluid next to a wall sees a full kernel support."""
    return max(2, math.ceil(2.0 * coef_h))


def lattice(lo, hi, dp: float, dims: int) -> np.ndarray:
    """Cell-centred lattice points of spacing dp filling the box [lo, hi] (rounded to whole cells).

    Returns an (n, 3) array; in 2D the y coordinate is 0.
    """
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    axes = []
    for a in range(3):
        if dims == 2 and a == 1:
            axes.append(np.zeros(1))
            continue
        count = int(round((hi[a] - lo[a]) / dp))
        axes.append(lo[a] + (np.arange(max(count, 0)) + 0.5) * dp)
    grid = np.meshgrid(*axes, indexing="ij")
    return np.stack([g.ravel() for g in grid], axis=1)


def inside_box(points: np.ndarray, lo, hi, dims: int) -> np.ndarray:
    """Which points lie strictly inside the box (y ignored in 2D)."""
    inside = np.ones(len(points), dtype=bool)
    for a in range(3):
        if dims == 2 and a == 1:
            continue
        inside &= (points[:, a] > lo[a]) & (points[:, a] < hi[a])
    return inside


def open_tank_walls(inner_lo, inner_hi, dp: float, layers: int, dims: int) -> np.ndarray:
    """Wall particles of a tank with floor and side walls around [inner_lo, inner_hi], open top."""
    pad = layers * dp
    outer_lo = np.array(inner_lo, dtype=np.float64) - pad
    outer_hi = np.array(inner_hi, dtype=np.float64) + pad
    outer_hi[2] = inner_hi[2]  # open top: the side walls end at the tank rim
    if dims == 2:
        outer_lo[1] = outer_hi[1] = 0.0
    points = lattice(outer_lo, outer_hi, dp, dims)
    inner_hi_open = np.array(inner_hi, dtype=np.float64)
    inner_hi_open[2] = np.inf
    return points[~inside_box(points, inner_lo, inner_hi_open, dims)]


def particle_volume(dp: float, dims: int) -> float:
    return dp**dims


def build_state(config: RunConfig, fluid_points: np.ndarray, wall_points: np.ndarray,
                free_surface_z: float | None) -> ParticleState:
    """Fluid at rest plus wall particles, with hydrostatic density below ``free_surface_z``.

    Every particle has mass rho0 dp^dims (as in DualSPHysics); density then carries the
    hydrostatic pressure so that the column starts in equilibrium.
    """
    f, n = config.fluid, config.numerics
    dims = config.scene.dims
    points = np.concatenate([fluid_points, wall_points])
    kind = np.concatenate([np.full(len(fluid_points), FLUID, np.int8), np.full(len(wall_points), WALL, np.int8)])
    if free_surface_z is None:
        rho = np.full(len(points), f.rho0)
    else:
        rho = hydrostatic_density(free_surface_z - points[:, 2], f.rho0, f.tait_b, f.gamma, f.gravity)
    mass = np.full(len(points), f.rho0 * particle_volume(n.dp, dims))
    zero = np.zeros(len(points))
    return ParticleState(points[:, 0], points[:, 1], points[:, 2], zero, zero, zero, rho, mass, kind)


def check_dims(name: str, dims, allowed: tuple[int, ...] = (2, 3)) -> None:
    """``scene.dims`` must be one of ``allowed`` for scene ``name``."""
    check_range("scene.dims", dims, lambda v: v in allowed, " or ".join(map(str, allowed)), integer=True,
                context=f"for scene {name!r}")


def check_positive(where: str, value, unit: str = "m") -> None:
    check_range(where, value, lambda v: v > 0, f"> 0 {unit}")


def check_resolved(where: str, length: float, dp: float, cells: int = 4) -> None:
    """A length must span at least a few particle spacings to be represented at all."""
    if length < cells * dp:
        raise ConfigError(
            f"{where} = {length!r} m is too short for numerics.dp = {dp!r} m: allowed >= {cells} dp = {cells * dp:.4g} m"
        )
