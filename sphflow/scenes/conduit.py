"""Shared builder of circular-conduit scenes: walls, buffer-zone inflow, prefill, outflow, probes.

Used by the pipe-bend and straight-pipe scenes. The inflow section is at s_in = -L_up (x_in),
the outflow section at the downstream end; see sphflow.sph.open_boundaries for the buffer
zone and sphflow.scenes.pipe_geometry for the lattices.

Inflow state. Q follows from Fr0 = Q / sqrt(g D h0^4) (Hager). The buffer column starts
delta_z above the first wall layer; its speed is V_b = Q / (n dp^2) with n the particles per
slice, so the prescribed discharge is exact for the discrete column. Its shape, and the
controller that matches the gauge depth it produces to h0 during spin-up, are in
sphflow.scenes.gauge_matching.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..config import OMITTED_AT_DEFAULT, ConfigError, RunConfig, check_range, out_of_range
from ..diagnostics.sections import Section, SectionProbe
from ..hydraulics import discharge_from_froude, flow_area, hydraulic_depth, supercritical_threshold_fr0
from ..sph.eos import hydrostatic_density
from ..sph.open_boundaries import BufferInflow, PlaneOutflow
from ..sph.state import BUFFER, FLUID, GONE, WALL, ParticleState
from .base import SceneSetup, check_positive, wall_layers
from .conduit_facts import ConduitFacts
from .gauge_matching import Column, GaugeDepthController, full_rows_column, row_top, uniform_velocity_column
from .pipe_geometry import Centreline, sweep_section, wall_ring, water_column
from .steady_watch import TRANSITS_BEFORE_STEADY, SteadyWatch, is_filled_to_outflow, steady_watch_of

#: How far the start's uniform-flow state reaches (ConduitInflow.prefill_extent).
PREFILL_EXTENTS = ("upstream", "conduit")

#: Slices in the recycled buffer column: the kernel support (2h) plus two, so that fluid at
#: the inflow section always sees a full support of buffer particles upstream.
BUFFER_EXTRA_SLICES = 2


def buffer_slices(coef_h: float) -> int:
    return int(math.ceil(2.0 * coef_h)) + BUFFER_EXTRA_SLICES


def check_buffer_options(offset_dp, mode) -> None:
    """The buffer-zone inflow's own options, shared by every scene that has one."""
    check_range("scene.buffer_offset_dp", offset_dp, lambda v: 0.0 <= v <= 5.0,
                "[0, 5] (delta_z = buffer_offset_dp * dp, >= 0)")
    if mode not in ("recycle", "preload"):
        raise out_of_range("scene.inflow_mode", mode, "'recycle' or 'preload'")


@dataclass(frozen=True)
class ConduitInflow:
    """The inflow fields every conduit scene has (the scenes add their geometry)."""

    diameter: float = 0.15
    """Pipe diameter D [m]."""
    h0_over_D: float = 0.6
    """Relative inflow depth h0/D at the gauge."""
    froude: float = 2.28
    """Inflow Froude number Fr0 = Q / sqrt(g D h0^4)."""
    gauge_distance: float = 0.3
    """Distance of the gauging section upstream of the bend start (straight pipe: of its end) [m]."""
    buffer_offset_dp: float = 1.0
    """delta_z / dp: the closest distance from the first wall layer to the buffer column. The
    reference paper chose it by the pressure the entering water raises in the walls (its section
    1; 2 dp in its code). In the circular pipe the column is a square lattice, so its particles
    next to the wall stand delta_z to delta_z + dp from it: at delta_z = dp, the lattice every
    dynamic-boundary scene starts with, their median distance (1.62 dp) is the one the walls keep
    in the developed flow (1.45-1.6 dp), while a column at 1.5 dp (median 1.96 dp) flows into the
    surplus gap after the inflow section and raises a standing cross-wave (1.1-1.3 dp at the
    walls at 10 mm, 0.1 dp at delta_z = dp; docs/method.md)."""
    buffer_rows: int = 0
    """Rows of the buffer column, set by hand; 0 = chosen automatically (see match_gauge)."""
    match_gauge: bool = True
    """With buffer_rows = 0 and inflow_mode = 'recycle': adjust the column during spin-up until the
    measured gauge depth is h0 (otherwise the column moves at the uniform-flow velocity V0, the
    reference paper's choice, and the gauge depth is only recorded)."""
    gauge_tolerance: float = 0.02
    """Relative tolerance of the gauge-depth match, |h_gauge / h0 - 1|."""
    gauge_corrections: int = 3
    """Most changes of the buffer column the gauge-depth match may make."""
    inflow_mode: str = "recycle"
    """'recycle' (short column refilled with outflow particles) or 'preload' (column V t_end long)."""
    prefill: bool = True
    """Start with the upstream reach filled with the uniform-flow state (the reference paper starts empty)."""
    prefill_extent: str = field(default="upstream", metadata=OMITTED_AT_DEFAULT)
    """With prefill: 'upstream' fills the reach from the inflow to the bend start; 'conduit'
    carries the same state (depth h0, speed Q / (n dp^2) along the local axis, hydrostatic
    density) on through the bend and the downstream reach to the outflow, so that no front has
    to cross the domain; such a run may stop once the inflow's state has passed the farthest
    probed section and two steady windows have followed (sphflow.scenes.steady_watch). It
    reaches the same steady state as 'upstream' and saves no particle-steps (docs/method.md)."""


@dataclass(frozen=True)
class InflowSpec:
    """The inflow a conduit scene asks for, resolved to numbers."""

    diameter: float
    h0: float
    discharge: float
    buffer_offset: float
    column: Column
    mode: str
    prefill: bool
    prefill_extent: str
    match_gauge: bool
    gauge_tolerance: float
    gauge_corrections: int


def check_inflow_fields(scene, config: RunConfig) -> None:
    """The checks shared by conduit scenes (issue: bad input is an error before compute)."""
    check_positive("scene.diameter", scene.diameter)
    h0_over_D, froude = scene.h0_over_D, scene.froude
    check_range("scene.h0_over_D", h0_over_D, lambda v: 0.0 < v < 1.0, "(0, 1)")
    check_range("scene.froude", froude, lambda v: v > 1.0, "finite and > 1 (the buffer-zone inflow of the reference "
                "paper prescribes supercritical flow; Fr0 <= 1 is not supercritical)")
    threshold = float(supercritical_threshold_fr0(h0_over_D))
    check_range("scene.froude", froude, lambda v: v > threshold,
                f"> {threshold:.4g}, where the flow becomes supercritical (classical Froude number "
                f"V/sqrt(g A/b) = 1); the buffer-zone inflow is for supercritical flow",
                context=f"for h0/D = {h0_over_D}")
    check_buffer_options(scene.buffer_offset_dp, scene.inflow_mode)
    if scene.prefill_extent not in PREFILL_EXTENTS:
        raise out_of_range("scene.prefill_extent", scene.prefill_extent, " or ".join(map(repr, PREFILL_EXTENTS)))
    if scene.prefill_extent != "upstream" and scene.prefill is not True:
        raise ConfigError(f"scene.prefill_extent = {scene.prefill_extent!r} needs scene.prefill = true "
                          f"(scene.prefill = {scene.prefill!r}): there is nothing to extend")
    offset = scene.buffer_offset_dp
    rows = scene.buffer_rows
    check_range("scene.buffer_rows", rows, lambda v: v >= 0,
                "an integer >= 0 (0 = matched automatically to h0 at the gauge)", integer=True)
    dp = config.numerics.dp
    D = scene.diameter
    if D < 6 * dp:
        raise ConfigError(f"scene.diameter = {D!r} m is too small for numerics.dp = {dp!r} m: allowed >= 6 dp = "
                          f"{6 * dp:.4g} m (the pipe must span a few kernel supports)")
    h0 = h0_over_D * D
    if h0 < 2 * dp:
        raise ConfigError(f"scene.h0_over_D = {h0_over_D!r} gives h0 = {h0:.4g} m, less than 2 dp = {2 * dp:.4g} m: "
                          f"the flow would be under two particles deep")
    if rows and row_top(dp, offset * dp, rows) > D:
        raise ConfigError(f"scene.buffer_rows = {rows!r} is out of range: the column would rise above the crown "
                          f"(allowed <= {int((D - offset * dp + dp) / dp)})")
    if not isinstance(scene.match_gauge, bool):
        raise out_of_range("scene.match_gauge", scene.match_gauge, "true or false")
    check_range("scene.gauge_tolerance", scene.gauge_tolerance, lambda v: 0.001 <= v <= 0.2,
                "[0.001, 0.2] (relative to h0)")
    check_range("scene.gauge_corrections", scene.gauge_corrections, lambda v: 1 <= v <= 10,
                "an integer in [1, 10]", integer=True)


def run_time_needed(scene, config: RunConfig) -> tuple[float, str]:
    """Shortest t_end [s] in which a conduit run can become steady, and why.

    The inflow must be carried past the farthest watched section, and two steady windows must
    follow; and a run stops no sooner than its earliest stop (sphflow.scenes.steady_watch).
    Speeds are the uniform flow's V0 = Q / A(h0); the geometry comes from the scene's
    centreline and sections alone (nothing is built).
    """
    D = scene.diameter
    h0 = scene.h0_over_D * D
    velocity = float(discharge_from_froude(scene.froude, h0, D, config.fluid.gravity) / flow_area(h0, D))
    watch = steady_watch_of(scene, config, scene.centreline, scene.sections(config), velocity)
    carry = watch.carry_time
    windows = 2.0 * config.time.steady_window
    transit = watch.start_cleared
    if watch.filled_to_outflow and transit > carry + windows:
        return transit, (f"the start, filled to the outflow, is carried past the last probed section, at "
                         f"s = {max(sec.s for sec in watch.sections):.3g} m from the bend start, after "
                         f"{watch.flush_time:.3g} s at V0 = {velocity:.3g} m/s, then two steady windows of "
                         f"{config.time.steady_window:g} s")
    if transit > carry + windows:
        return transit, (f"{TRANSITS_BEFORE_STEADY:g} transits of the {watch.domain_length:.3g} m domain at "
                         f"V0 = {velocity:.3g} m/s before a run may stop as steady")
    return carry + windows, (f"the inflow reaches the last watched section, at s = {watch.last_watched_s:.3g} m "
                             f"from the bend start, after {carry:.3g} s at V0 = {velocity:.3g} m/s, then two "
                             f"steady windows of {config.time.steady_window:g} s")


def check_run_length(scene, config: RunConfig) -> None:
    """Refuse a run that is to stop when steady but is too short to become so (its class could
    not be established). A fixed-length run (time.stop_when_steady = false: tests, pipeline
    checks) may be short; its class is then inconclusive unless its evidence is decisive."""
    t = config.time
    if not (isinstance(t.t_end, (int, float)) and math.isfinite(t.t_end)) or t.stop_when_steady is not True:
        return  # the time checks name a bad value
    needed, why = run_time_needed(scene, config)
    check_range("time.t_end", t.t_end, lambda v: v >= needed,
                f">= {needed:.4g} s ({why}); a shorter run could not establish its flow class (for a "
                "deliberately short run set time.stop_when_steady = false)", unit="s",
                context=f"for scene {scene.name!r}")


def resolve_inflow(scene, config: RunConfig) -> InflowSpec:
    D = scene.diameter
    h0 = scene.h0_over_D * D
    dp = config.numerics.dp
    g = config.fluid.gravity
    discharge = float(discharge_from_froude(scene.froude, h0, D, g))
    offset = scene.buffer_offset_dp * dp
    if scene.buffer_rows:
        try:
            column = full_rows_column(D, dp, offset, scene.buffer_rows)
        except ValueError as err:
            raise ConfigError(f"scene.buffer_rows = {scene.buffer_rows!r} is out of range: {err}") from None
    else:
        column = uniform_velocity_column(D, dp, offset, h0, discharge, g)
    match = scene.match_gauge and not scene.buffer_rows and scene.inflow_mode == "recycle"
    return InflowSpec(D, h0, discharge, offset, column, scene.inflow_mode, scene.prefill, scene.prefill_extent,
                      match, scene.gauge_tolerance, scene.gauge_corrections)


def max_conduit_speed(scene, config: RunConfig, drop: float) -> float:
    """Energy bound on the flow speed: the inflow's total head spent falling to the lowest invert."""
    D = scene.diameter
    h0 = scene.h0_over_D * D
    g = config.fluid.gravity
    v0 = discharge_from_froude(scene.froude, h0, D, g) / flow_area(h0, D)
    return math.sqrt(v0 * v0 + 2.0 * g * (h0 + max(drop, 0.0)))


def build_conduit(config: RunConfig, centreline: Centreline, inflow: InflowSpec,
                  sections: list[Section]) -> SceneSetup[ConduitFacts]:
    f, num, t = config.fluid, config.numerics, config.time
    dp, D = num.dp, inflow.diameter
    mass = f.rho0 * dp**3
    layers = wall_layers(num.coef_h)
    s_in, s_out = centreline.s_inflow, centreline.s_outflow
    x_in = float(centreline.frame(s_in)[0])
    n_buffer = buffer_slices(num.coef_h)
    buffer_length = n_buffer * dp

    walls = sweep_section(centreline, wall_ring(D, dp, layers), s_in - buffer_length, s_out, dp)

    column = inflow.column
    template = column.template
    velocity = column.velocity(inflow.discharge, dp)
    z_in = float(centreline.invert_z(s_in))
    template_rho = column.density(f.rho0, f.tait_b, f.gamma, f.gravity)
    template_yz = np.stack([template[:, 0], template[:, 1] + z_in], axis=1)

    if inflow.mode == "preload":
        n_slices = int(math.ceil(velocity * t.t_end / dp)) + n_buffer
    else:
        n_slices = n_buffer
    slice_x = x_in - (np.arange(n_slices) + 0.5) * dp
    slope = centreline.slope
    bx = np.repeat(slice_x, len(template))
    by = np.tile(template_yz[:, 0], n_slices)
    bz = np.tile(template_yz[:, 1], n_slices) + slope * (x_in - bx)
    buffer = np.stack([bx, by, bz], axis=1)
    buffer_rho = np.tile(template_rho, n_slices)

    fluid, fluid_v, fluid_rho = prefill_state(config, centreline, inflow)

    if inflow.mode == "recycle":
        full = len(water_column(D, dp, D + dp, dp))
        # room for a fuller buffer column too (the gauge-depth match may add particles per slice)
        capacity = int(full * (s_out - s_in) / dp * 1.1) + (n_buffer + 4) * full
        spare = max(capacity - len(fluid), (n_buffer + 4) * full)
    else:
        spare = 0

    points = np.concatenate([fluid, buffer, walls])
    lo = points.min(axis=0) - (layers + 4) * dp - 2.0 * num.h
    hi = points.max(axis=0) + (layers + 4) * dp + 2.0 * num.h
    spare_points = np.tile(lo, (spare, 1))
    all_points = np.concatenate([points, spare_points])
    kind = np.concatenate([np.full(len(fluid), FLUID, np.int8), np.full(len(buffer), BUFFER, np.int8),
                           np.full(len(walls), WALL, np.int8), np.full(spare, GONE, np.int8)])
    rho = np.concatenate([fluid_rho, buffer_rho, np.full(len(walls), f.rho0), np.full(spare, f.rho0)])
    rest = np.zeros(len(walls) + spare)
    vx = np.concatenate([fluid_v[:, 0], np.full(len(buffer), velocity), rest])
    vy = np.concatenate([fluid_v[:, 1], np.zeros(len(buffer)), rest])
    vz = np.concatenate([fluid_v[:, 2], np.full(len(buffer), -slope * velocity), rest])
    state = ParticleState(all_points[:, 0], all_points[:, 1], all_points[:, 2], vx, vy, vz, rho,
                          np.full(len(all_points), mass), kind)

    inflow_hook = BufferInflow(x_in, float(slice_x[-1]), template_yz, template_rho, velocity, dp, mass,
                               mode=inflow.mode, buffer_length=buffer_length, slope=slope)
    px, py, tx, ty, _, _ = centreline.frame(s_out)
    z_out = float(centreline.invert_z(s_out))
    outflow_hook = PlaneOutflow((float(px), float(py), z_out), (float(tx), float(ty), -slope))
    probe = SectionProbe(centreline, D, dp, num.h, sections, f.rho0, f.tait_b, f.gamma, f.gravity)
    mean_velocity = inflow.discharge / flow_area(inflow.h0, D)
    hooks = [outflow_hook, inflow_hook]
    controller = None
    if inflow.match_gauge:
        carry_time = SteadyWatch(centreline, sections, mean_velocity).carry_time
        controller = gauge_controller(config, centreline, inflow, inflow_hook, sections, carry_time)
        hooks.append(controller)
    facts = ConduitFacts(
        centreline=centreline, diameter=D, h0=inflow.h0, discharge=inflow.discharge, mean_velocity=mean_velocity,
        buffer_velocity=velocity, buffer_rows=column.rows, buffer_offset=inflow.buffer_offset,
        particles_per_buffer_slice=len(template), wall_particles=len(walls), inflow=inflow_hook,
        outflow=outflow_hook, probe=probe, sections=sections, gauge_controller=controller,
        filled_to_outflow=is_filled_to_outflow(inflow.prefill, inflow.prefill_extent),
        steady_window=t.steady_window)
    return SceneSetup(state, tuple(lo), tuple(hi), 3, facts, hooks)


def prefill_reach_end(centreline: Centreline, extent: str) -> float:
    """Arc length [m] to which the start's uniform-flow state reaches: the bend start, or the outflow."""
    return centreline.s_outflow if extent == "conduit" else min(0.0, centreline.s_outflow)


def prefill_state(config: RunConfig, centreline: Centreline,
                  inflow: InflowSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, velocities and densities of the water the run starts with (none without prefill).

    The uniform-flow state: the cross-section lattice up to h0 swept along the centreline from
    the inflow section to :func:`prefill_reach_end`, every particle moving at V = Q / (n dp^2)
    (n particles per slice, so the discharge is Q for the lattice, as for the buffer column)
    along the local axis of the conduit, and its density in hydrostatic balance below h0.
    """
    f, dp = config.fluid, config.numerics.dp
    if not inflow.prefill:
        return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0)
    section = water_column(inflow.diameter, dp, inflow.h0 + 1e-9 * dp, dp)
    end = prefill_reach_end(centreline, inflow.prefill_extent)
    points = sweep_section(centreline, section, centreline.s_inflow, end, dp)
    speed = inflow.discharge / (len(section) * dp * dp)
    s, _, zeta = centreline.locate(points[:, 0], points[:, 1], points[:, 2])
    _, _, tx, ty, _, _ = centreline.frame(s)
    # the invert falls by the slope per metre of centreline, so the axis is (tx, ty, -S)
    velocity = speed * np.stack([tx, ty, np.full(len(s), -centreline.slope)], axis=1)
    rho = hydrostatic_density(inflow.h0 - zeta, f.rho0, f.tait_b, f.gamma, f.gravity)
    return points, velocity, rho


def gauge_controller(config: RunConfig, centreline: Centreline, inflow: InflowSpec, inflow_hook,
                     sections: list[Section], carry_time: float) -> GaugeDepthController:
    f, num = config.fluid, config.numerics
    D, h0, Q = inflow.diameter, inflow.h0, inflow.discharge
    gauge = next(sec for sec in sections if sec.kind == "gauge")
    probe = SectionProbe(centreline, D, num.dp, num.h, [gauge], f.rho0, f.tait_b, f.gamma, f.gravity)
    velocity = Q / float(flow_area(h0, D))
    wave = math.sqrt(f.gravity * float(hydraulic_depth(h0, D)))
    return GaugeDepthController(
        inflow_hook, probe, inflow.column, diameter=D, dp=num.dp, offset=inflow.buffer_offset, h0=h0,
        discharge=Q, gravity=f.gravity, density_args=(f.rho0, f.tait_b, f.gamma, f.gravity),
        distance=gauge.s - centreline.s_inflow, slow_speed=velocity - wave,
        tolerance=inflow.gauge_tolerance, max_corrections=inflow.gauge_corrections, t_end=config.time.t_end,
        # after a change: carried past the watched sections, then two steady windows; a run of
        # fixed length (no stop when steady) may use all of it
        settle_time=carry_time + 2.0 * config.time.steady_window if config.time.stop_when_steady else 0.0)
