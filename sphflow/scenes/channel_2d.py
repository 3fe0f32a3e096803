"""The reference paper's 2D inflow test (the paper's section 1, Fig. 5): a buffer column over a bottom wall.

A water column of depth ``column_depth`` moves at ``velocity`` through the inflow section
x = 0 onto a horizontal bottom of dynamic boundary particles and leaves at x = ``length``.
The column sits delta_z = ``buffer_offset_dp`` dp above the first wall layer; the reference paper compares
delta_z = dp, 1.5 dp and 2 dp at dp = 1 mm, 2 m/s and 0.05 m, and finds fluid bouncing off the
wall at the inflow for delta_z = dp and none for 2 dp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..config import RunConfig, check_range
from ..sph.eos import hydrostatic_density
from ..sph.open_boundaries import BufferInflow, PlaneOutflow
from ..sph.state import BUFFER, FLUID, GONE, WALL, ParticleState
from .base import SceneSetup, check_positive, check_resolved, lattice, wall_layers
from .conduit import buffer_slices, check_buffer_options


@dataclass(frozen=True)
class ChannelFacts:
    """What a built 2D channel tells the inflow test that runs it."""

    inflow: BufferInflow
    """The buffer-zone inflow (a post-step hook)."""
    outflow: PlaneOutflow
    """The outflow plane at x = length (a post-step hook)."""
    column_top: float
    """Top of the buffer column [m above the bottom's surface]."""
    rows: int
    """Rows of particles in the buffer column."""
    buffer_offset: float
    """delta_z: gap between the first wall layer and the column [m]."""
    first_wall_layer_z: float
    """z of the first (top) layer of bottom wall particles [m]; fluid-to-wall gaps are measured from it."""


@dataclass(frozen=True)
class Channel2D:
    name: ClassVar[str] = "channel_2d"
    dims: ClassVar[int] = 2
    length: float = 0.4
    """Channel length from the inflow to the outflow section [m]."""
    column_depth: float = 0.05
    """Depth of the buffer water column [m] (reference paper: 0.05 m)."""
    velocity: float = 2.0
    """Prescribed buffer velocity [m/s] (reference paper: 2 m/s)."""
    buffer_offset_dp: float = 2.0
    """delta_z / dp: gap between the first wall layer and the column (the reference paper compares 1, 1.5, 2)."""
    inflow_mode: str = "recycle"
    """'recycle' or 'preload' (see sphflow.sph.open_boundaries)."""
    prefill: bool = False
    """Start with the channel filled at the column depth (the reference paper starts empty)."""

    def validate(self, config: RunConfig) -> None:
        dp = config.numerics.dp
        check_positive("scene.length", self.length)
        check_resolved("scene.length", self.length, dp, cells=8)
        check_positive("scene.column_depth", self.column_depth)
        check_resolved("scene.column_depth", self.column_depth, dp, cells=3)
        check_positive("scene.velocity", self.velocity, "m/s")
        check_buffer_options(self.buffer_offset_dp, self.inflow_mode)
        t = config.time
        needed = self.settle_time() + 2.0 * t.output_interval
        if isinstance(t.t_end, (int, float)) and isinstance(t.output_interval, (int, float)):
            check_range("time.t_end", t.t_end, lambda v: v >= needed,
                        f">= {needed:.4g} s (the test measures once the front has left the channel, 1.2 length / "
                        f"velocity = {self.settle_time():.4g} s, and needs two samples after that)", unit="s",
                        context=f"for scene {self.name!r}")

    def settle_time(self) -> float:
        """When the front has left the channel [s]: the inflow test measures from then on."""
        return 1.2 * self.length / self.velocity

    def early_time(self) -> float:
        """When the front is half-way down the channel [s]: the early picture of the paper's Fig. 5."""
        return 0.5 * self.length / self.velocity

    def max_flow_speed(self, config: RunConfig) -> float:
        """Energy bound: the column's velocity head plus its fall onto the bottom."""
        g = config.fluid.gravity
        return math.sqrt(self.velocity**2 + 2.0 * g * (self.column_depth + self.buffer_offset_dp * config.numerics.dp))

    def rows(self, dp: float) -> int:
        return max(1, int(round(self.column_depth / dp)))

    def particle_estimate(self, config: RunConfig):
        """The particles :meth:`build` would make, from the geometry alone (sphflow.scenes.estimate)."""
        from .estimate import channel_2d_count

        return channel_2d_count(self, config)

    def build(self, config: RunConfig) -> SceneSetup[ChannelFacts]:
        f, num, t = config.fluid, config.numerics, config.time
        dp = num.dp
        layers = wall_layers(num.coef_h)
        mass = f.rho0 * dp * dp
        n_buffer = buffer_slices(num.coef_h)
        buffer_length = n_buffer * dp
        offset = self.buffer_offset_dp * dp
        rows = self.rows(dp)
        z_rows = offset - 0.5 * dp + np.arange(rows) * dp
        top = z_rows[-1] + 0.5 * dp
        template_rho = hydrostatic_density(top - z_rows, f.rho0, f.tait_b, f.gamma, f.gravity)
        template_yz = np.stack([np.zeros(rows), z_rows], axis=1)
        n_slices = n_buffer + (int(math.ceil(self.velocity * t.t_end / dp)) if self.inflow_mode == "preload" else 0)
        slice_x = -(np.arange(n_slices) + 0.5) * dp
        buffer = np.stack([np.repeat(slice_x, rows), np.zeros(n_slices * rows), np.tile(z_rows, n_slices)], axis=1)
        walls = lattice((-buffer_length, 0.0, -layers * dp), (self.length, 0.0, 0.0), dp, 2)
        if self.prefill:
            fluid = lattice((0.0, 0.0, 0.0), (self.length, 0.0, rows * dp), dp, 2)
            fluid_rho = hydrostatic_density(rows * dp - fluid[:, 2], f.rho0, f.tait_b, f.gamma, f.gravity)
        else:
            fluid, fluid_rho = np.zeros((0, 3)), np.zeros(0)
        spare = (int(round(self.length / dp)) + 4) * (rows + 4) if self.inflow_mode == "recycle" else 0
        lo = np.array([-(n_slices + layers + 4) * dp, -dp, -(layers + 4) * dp])
        hi = np.array([self.length + (layers + 4) * dp, dp, top + 0.5 * self.length + 0.1])
        points = np.concatenate([fluid, buffer, walls, np.tile(lo, (spare, 1))])
        kind = np.concatenate([np.full(len(fluid), FLUID, np.int8), np.full(len(buffer), BUFFER, np.int8),
                               np.full(len(walls), WALL, np.int8), np.full(spare, GONE, np.int8)])
        rho = np.concatenate([fluid_rho, np.tile(template_rho, n_slices), np.full(len(walls) + spare, f.rho0)])
        vx = np.concatenate([np.full(len(fluid), self.velocity), np.full(len(buffer), self.velocity),
                             np.zeros(len(walls) + spare)])
        state = ParticleState(points[:, 0], points[:, 1], points[:, 2], vx, 0.0, 0.0, rho,
                              np.full(len(points), mass), kind)
        inflow = BufferInflow(0.0, float(slice_x[-1]), template_yz, template_rho, self.velocity, dp, mass,
                              mode=self.inflow_mode, buffer_length=buffer_length)
        outflow = PlaneOutflow((self.length, 0.0, 0.0), (1.0, 0.0, 0.0))
        facts = ChannelFacts(inflow, outflow, column_top=top, rows=rows, buffer_offset=offset,
                             first_wall_layer_z=-0.5 * dp)
        return SceneSetup(state, tuple(lo), tuple(hi), 2, facts, [outflow, inflow])
