"""How many particles a scene will have, from its geometry alone: nothing is built or allocated.

Building a scene lays out every particle at once; at a spacing too fine for the machine that
alone runs out of memory (the calibration bend at dp = 0.5 mm has about 150 million particle
slots). These counts follow the builders' lattices by arithmetic (rows of a cross-section,
stations along the conduit, boxes of a tank), so they cost milliseconds at any spacing, and
agree with the built scenes up to round-off at the ends of lattice rows
(tests/test_memory_estimate.py). sphflow.memory turns them into bytes; sphflow.study.cost
into particle-steps.

Each count gives

- ``slots``: the particle slots the built scene allocates, the parked pool of a recycled
  inflow included (what memory is spent on);
- ``developed``: the particles computed per step once the flow has developed (what time is
  spent on): a conduit's walls and buffer and fluid filling the whole reach at h0 (it starts
  with the upstream reach only), the 2D inflow channel filled at the column depth, a tank
  what it starts with;
- ``box_lo``, ``box_hi``: the domain box the scene hands to the cell grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..config import RunConfig
from ..hydraulics import discharge_from_froude, flow_area
from .base import wall_layers
from .pipe_geometry import EXACT_LIMIT, Centreline, column_count, ring_count, ring_etas, sweep_count, water_column


@dataclass(frozen=True)
class ParticleCount:
    """A scene's size, estimated without building it (see the module docstring)."""

    slots: float
    developed: float
    box_lo: tuple[float, float, float]
    box_hi: tuple[float, float, float]
    dims: int


def _floor(x: float) -> float:
    return float(math.floor(x)) if x < 1e15 else x


def _ceil(x: float) -> float:
    return float(math.ceil(x)) if x < 1e15 else x


def _count(lo: float, hi: float, dp: float) -> float:
    """Points of :func:`sphflow.scenes.base.lattice` along one axis of [lo, hi]."""
    x = (hi - lo) / dp
    return max(float(round(x)) if x < 1e15 else x, 0.0)


def _inside(lo: float, hi: float, a: float, b: float, dp: float) -> float:
    """Points of the lattice of [lo, hi] along one axis strictly inside (a, b)."""
    n = _count(lo, hi, dp)
    if n > 1e15:
        return max(min(b, hi) - max(a, lo), 0.0) / dp
    first = max(math.floor((a - lo) / dp - 0.5) + 1, 0)  # first i with lo + (i + 1/2) dp > a
    last = int(n) - 1  # last i with lo + (i + 1/2) dp < b
    if math.isfinite(b):
        last = min(math.ceil((b - lo) / dp - 0.5) - 1, last)
    return float(max(last - first + 1, 0))


# --------------------------------------------------------------------------- conduits


def conduit_count(config: RunConfig, centreline: Centreline, scene) -> ParticleCount:
    """The count of :func:`sphflow.scenes.conduit.build_conduit` for a conduit ``scene`` (its
    inflow fields, sphflow.scenes.conduit.ConduitInflow) along ``centreline``. The buffer
    column is not chosen here (that lays out every candidate column): it is counted as the
    uniform flow's particles per slice, which the column moving at V0 has to within a few."""
    from .conduit import buffer_slices, prefill_reach_end
    from .gauge_matching import row_top

    num, t = config.numerics, config.time
    dp, D = num.dp, scene.diameter
    h0 = scene.h0_over_D * D
    offset = scene.buffer_offset_dp * dp
    layers = wall_layers(num.coef_h)
    s_in, s_out = centreline.s_inflow, centreline.s_outflow
    n_buffer = buffer_slices(num.coef_h)
    buffer_length = n_buffer * dp

    ring = ring_count(D, dp, layers)
    walls = sweep_count(centreline, ring, s_in - buffer_length, s_out, dp, ring_etas(D, dp, layers))
    uniform = column_count(D, dp, h0 + 1e-9 * dp, dp)
    if scene.buffer_rows:
        per_slice = column_count(D, dp, row_top(dp, offset, scene.buffer_rows) + 0.5 * dp, offset)
    else:
        per_slice = uniform
    n_slices = float(n_buffer)
    if scene.inflow_mode == "preload":
        discharge = float(discharge_from_froude(scene.froude, h0, D, config.fluid.gravity))
        velocity = discharge / (max(per_slice, 1.0) * dp * dp)
        n_slices += _ceil(velocity * t.t_end / dp)
    buffer = n_slices * per_slice
    fluid = 0.0
    if scene.prefill:
        end = prefill_reach_end(centreline, scene.prefill_extent)
        etas = water_column(D, dp, h0 + 1e-9 * dp, dp)[:, 0] if uniform <= EXACT_LIMIT else None
        fluid = sweep_count(centreline, uniform, s_in, end, dp, etas)
    spare = 0.0
    if scene.inflow_mode == "recycle":
        full = column_count(D, dp, D + dp, dp)
        capacity = _floor(full * (s_out - s_in) / dp * 1.1) + (n_buffer + 4) * full
        spare = max(capacity - fluid, (n_buffer + 4) * full) if math.isfinite(capacity + fluid) else math.inf
    developed = walls + buffer + float(flow_area(h0, D)) * (s_out - s_in) / dp / dp / dp

    # The box: the walls (and a preloaded column upstream) plus the builder's margin.
    r_out = 0.5 * D + (layers - 0.5) * dp
    s = np.concatenate([[s_in - buffer_length + 0.5 * dp, 0.0],
                        np.linspace(0.0, centreline.arc_length, 91), [s_out - 0.5 * dp]])
    x, y, _, _, nx, ny = centreline.frame(s)
    xs = np.concatenate([x + r_out * nx, x - r_out * nx])
    ys = np.concatenate([y + r_out * ny, y - r_out * ny])
    z_invert = centreline.invert_z(s)
    x_in = float(centreline.frame(s_in)[0])
    x_min = min(float(xs.min()), x_in - (n_slices - 0.5) * dp)
    margin = (layers + 4) * dp + 2.0 * num.h
    lo = (x_min - margin, float(ys.min()) - margin, float(z_invert.min()) + 0.5 * D - r_out - margin)
    hi = (float(xs.max()) + margin, float(ys.max()) + margin, float(z_invert.max()) + 0.5 * D + r_out + margin)
    return ParticleCount(fluid + buffer + walls + spare, developed, lo, hi, 3)


# --------------------------------------------------------------------------- the 2D inflow channel


def channel_2d_count(scene, config: RunConfig) -> ParticleCount:
    """The count of :meth:`sphflow.scenes.channel_2d.Channel2D.build`."""
    from .conduit import buffer_slices

    num, t = config.numerics, config.time
    dp = num.dp
    layers = wall_layers(num.coef_h)
    n_buffer = buffer_slices(num.coef_h)
    rows = float(scene.rows(dp)) if scene.column_depth / dp < 1e15 else scene.column_depth / dp
    n_slices = float(n_buffer)
    if scene.inflow_mode == "preload":
        n_slices += _ceil(scene.velocity * t.t_end / dp)
    buffer = n_slices * rows
    along = _count(0.0, scene.length, dp)
    walls = _count(-n_buffer * dp, scene.length, dp) * layers
    fluid = along * rows if scene.prefill else 0.0
    spare = (along + 4) * (rows + 4) if scene.inflow_mode == "recycle" else 0.0
    offset = scene.buffer_offset_dp * dp
    top = offset + (rows - 1) * dp
    lo = (-(n_slices + layers + 4) * dp, -dp, -(layers + 4) * dp)
    hi = (scene.length + (layers + 4) * dp, dp, top + 0.5 * scene.length + 0.1)
    developed = walls + buffer + rows * scene.length / dp
    return ParticleCount(fluid + buffer + walls + spare, developed, lo, hi, 2)


# --------------------------------------------------------------------------- tanks


def _open_tank_walls(inner_hi, dp: float, layers: int, dims: int) -> float:
    """len(open_tank_walls((0, 0, 0), inner_hi, dp, layers, dims))."""
    pad = layers * dp
    axes = (0, 1, 2) if dims == 3 else (0, 2)
    outer, inner = 1.0, 1.0
    for a in axes:
        hi = inner_hi[a] + pad if a != 2 else inner_hi[2]
        outer *= _count(-pad, hi, dp)
        inner *= _inside(-pad, hi, 0.0, inner_hi[a] if a != 2 else math.inf, dp)
    return outer - inner


def _lattice(hi, dp: float, dims: int) -> float:
    axes = (0, 1, 2) if dims == 3 else (0, 2)
    return math.prod(_count(0.0, hi[a], dp) for a in axes)


def dam_break_2d_count(scene, config: RunConfig) -> ParticleCount:
    """The count of :meth:`sphflow.scenes.dam_break.DamBreak2D.build` (what ``sphflow check
    dam_break`` runs)."""
    dp = config.numerics.dp
    layers = wall_layers(config.numerics.coef_h)
    L = scene.column_width
    H = L * scene.column_height_ratio
    length, top = L * scene.tank_length_ratio, L * scene.tank_height_ratio
    fluid = _lattice((L, 0.0, H), dp, 2)
    walls = _open_tank_walls((length, 0.0, top), dp, layers, 2)
    pad = (layers + 1) * dp
    n = fluid + walls
    return ParticleCount(n, n, (-pad, -dp, -pad), (length + pad, dp, top + H), 2)


def hydrostatic_tank_count(scene, config: RunConfig) -> ParticleCount:
    """The count of :meth:`sphflow.scenes.tank.HydrostaticTank.build`."""
    dp, dims = config.numerics.dp, scene.dims
    layers = wall_layers(config.numerics.coef_h)
    breadth = scene.breadth if dims == 3 else 0.0
    top = scene.water_depth + scene.freeboard
    fluid = _lattice((scene.width, breadth, scene.water_depth), dp, dims)
    walls = _open_tank_walls((scene.width, breadth, top), dp, layers, dims)
    pad = (layers + 1) * dp
    lo = (-pad, -pad if dims == 3 else -dp, -pad)
    hi = (scene.width + pad, breadth + pad if dims == 3 else dp, top + scene.water_depth)
    return ParticleCount(fluid + walls, fluid + walls, lo, hi, dims)


def dam_break_obstacle_count(scene, config: RunConfig) -> ParticleCount:
    """The count of :meth:`sphflow.scenes.dam_break_obstacle.DamBreakObstacle.build` (the
    ``sphflow bench`` scene)."""
    dp = config.numerics.dp
    layers = wall_layers(config.numerics.coef_h)
    tank = tuple(float(v) for v in scene.tank)
    fluid = _lattice(scene.water, dp, 3)
    walls = _open_tank_walls(tank, dp, layers, 3)
    (ox, oy), (sx, sy, sz) = scene.obstacle_corner, scene.obstacle_size
    block = (_inside(0.0, tank[0], ox, ox + sx, dp) * _inside(0.0, tank[1], oy, oy + sy, dp)
             * _inside(0.0, sz, -1.0, sz, dp))
    n = (fluid + walls + block) * scene.copies
    pad = (layers + 1) * dp
    pitch = tank[0] + 2.0 * layers * dp + 2.0 * config.numerics.h
    hi = ((scene.copies - 1) * pitch + tank[0] + pad, tank[1] + pad, 2.0 * tank[2])
    return ParticleCount(n, n, (-pad, -pad, -pad), hi, 3)


#: Scenes whose modules do not count themselves (``particle_estimate``), by name.
COUNTS = {"dam_break_2d": dam_break_2d_count, "hydrostatic_tank": hydrostatic_tank_count,
          "dam_break_obstacle": dam_break_obstacle_count}


def particle_count(config: RunConfig) -> ParticleCount:
    """The scene's :class:`ParticleCount`, from its geometry alone."""
    scene = config.scene
    if hasattr(scene, "particle_estimate"):
        return scene.particle_estimate(config)
    if scene.name in COUNTS:
        return COUNTS[scene.name](scene, config)
    raise ValueError(f"scene.name = {scene.name!r}: no particle estimate for this scene")


__all__ = ["ParticleCount", "particle_count", "conduit_count", "channel_2d_count", "dam_break_2d_count",
           "hydrostatic_tank_count", "dam_break_obstacle_count"]
