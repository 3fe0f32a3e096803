"""Cross-section probes of a conduit: surface elevation at the walls, depth, discharge, energy.

A section at arc length s_k takes the fluid particles in the band |s - s_k| < BAND_DP dp / 2
along the centreline (two particle slices). Band widths, all in units of dp and chosen to be
the smallest that always holds particles of a resolved flow:

- Wall band: particles whose distance from the pipe axis is at least D/2 - WALL_BAND_DP dp,
  i.e. the first one or two fluid layers along the wall (the first sits at D/2 - dp/2). The
  side is inner for eta > 0 (towards the bend centre) and outer for eta < 0. The free-surface
  elevation at a wall is the height above the local invert of the highest such particle plus
  dp/2 (a particle fills the half-spacing above its centre).
- Crown: the section counts as wetted at the crown when at least CROWN_MIN_PARTICLES particles
  of the wall band lie within CROWN_HALF_ANGLE_DEG of the crown (phi = 180 deg, phi measured
  around the pipe axis from the invert); two, so that a single splashed particle does not
  count. An angle, not a height, so that the test means the same at every spacing: a height
  band of 2 dp would take in the upper outer wall at coarse spacings.
- Dry arc: the largest arc along the wall (at radius D/2, in dp) between angularly successive
  particles of the wall band, all round the section; the whole perimeter pi D / dp when the
  band is empty. Small (about dp) when the wetted perimeter is closed, as when the helical
  wave has crossed the crown and come down the inner side (sphflow.diagnostics.wave_angle).
- Depth on the centreline (the gauge depth): the colour function c = sum_j V_j W(r - r_j),
  interpolated on the vertical line through the centreline, is 1 inside the water and falls to
  0 across the free surface; the depth is where c falls through 1/2 above the highest level
  with c >= 1/2 (levels dp/8 apart, the crossing interpolated linearly between them). On a
  lattice whose top row sits dp/2 below the surface, c = 0.499 at the surface with h = dp, so
  this reads a flat surface to about 0.01 dp, unlike the highest particle. The sum takes every
  particle within the kernel support 2h of the line (:data:`COLOUR_BAND_H` h along the
  centreline), not only the section's particle band: with one particle slice of the 2 dp band
  the interior c is about 0.70 and the 1/2 level falls about 0.3 dp below the surface.
- Discharge Q = (1/ds) sum_j w_j V_j u_j and flux-weighted energy head
  H = sum_j w_j V_j u_j H_j / sum_j w_j V_j u_j, with u_j the velocity along the centreline,
  V_j = m_j/rho_j, and w_j = R/(R - eta_j) in the bend (a particle's share of the section).
  H_j = z_j + (1/g) int dp/rho + |v_j|^2/(2 g) is Bernoulli's head for a barotropic fluid (the paper's
  Eq. 11); for Tait's law int_{rho0}^{rho} dp/rho = B gamma/((gamma-1) rho0) ((rho/rho0)^(gamma-1) - 1).
  The specific energy stored per section is H - z_invert(s_k).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..sph.kernels import kernel_sigma, kernel_value
from ..sph.state import FLUID

BAND_DP = 2.0
WALL_BAND_DP = 2.0
CROWN_HALF_ANGLE_DEG = 20.0
CROWN_MIN_PARTICLES = 2
LEVEL_STEP_DP = 0.125
COLOUR_BAND_H = 2.5
"""Half-width, in h, of the band along the centreline whose particles enter the colour function:
the kernel support 2h, widened by R/(R - 2h) for a line in a bend (2h of the line there can
span more centreline length on the inner side), which is at most 1.25 for R >= 10 h."""


@dataclass(frozen=True)
class Section:
    """A named cross-section: ``kind`` is gauge, upstream, bend or downstream."""

    s: float
    theta_deg: float
    kind: str


@njit(cache=True)
def colour_profile(px, py, pz, volume, line_x, line_y, levels, h, sigma):
    """Colour function sum_j V_j W at points (line_x, line_y, levels[k])."""
    inv_h = 1.0 / h
    out = np.zeros(levels.shape[0])
    support = 2.0 * h
    for j in range(px.shape[0]):
        dx = px[j] - line_x
        dy = py[j] - line_y
        d2 = dx * dx + dy * dy
        if d2 >= support * support:
            continue
        for k in range(levels.shape[0]):
            dz = pz[j] - levels[k]
            r2 = d2 + dz * dz
            if r2 < support * support:
                out[k] += volume[j] * kernel_value(math.sqrt(r2), inv_h, sigma)
    return out


def colour_surface_level(profile: np.ndarray, levels: np.ndarray) -> float:
    """Level where the colour ``profile`` falls through 1/2 above its highest wet level (NaN if dry).

    Linear between the two levels that bracket the crossing; the top level if c >= 1/2 there.
    """
    wet = np.flatnonzero(profile >= 0.5)
    if not len(wet):
        return math.nan
    k = int(wet[-1])
    if k + 1 >= len(levels):
        return float(levels[k])
    c_lo, c_hi = float(profile[k]), float(profile[k + 1])
    share = (c_lo - 0.5) / (c_lo - c_hi) if c_lo > c_hi else 0.0
    return float(levels[k] + share * (levels[k + 1] - levels[k]))


def largest_dry_arc(phi: np.ndarray) -> float:
    """Largest angular gap [rad] between successive angles ``phi`` around a circle (2 pi if none)."""
    if phi.size == 0:
        return 2.0 * math.pi
    ordered = np.sort(phi)
    wrap = 2.0 * math.pi - (ordered[-1] - ordered[0])
    return float(max(wrap, np.diff(ordered).max())) if ordered.size > 1 else 2.0 * math.pi


class SectionProbe:
    """Samples the sections of a conduit from the particle state (reads, never writes it)."""

    def __init__(self, centreline, diameter: float, dp: float, h: float, sections: list[Section],
                 rho0: float, tait_b: float, gamma: float, gravity: float):
        self.centreline = centreline
        self.diameter = float(diameter)
        self.dp = float(dp)
        self.h = float(h)
        self.sections = list(sections)
        self.rho0, self.tait_b, self.gamma, self.gravity = rho0, tait_b, gamma, gravity
        self.sigma = kernel_sigma(h, 3)
        self.levels = np.arange(0.0, diameter + 1e-12, LEVEL_STEP_DP * dp)

    def _pressure_head(self, rho):
        g = self.gamma
        return self.tait_b * g / ((g - 1.0) * self.rho0) * ((rho / self.rho0) ** (g - 1.0) - 1.0) / self.gravity

    def sample(self, state) -> dict[str, np.ndarray]:
        """One sample: per-section arrays (surface_elevation has shape (n_sections, 2))."""
        n = state.n_active
        fluid = state.kind[:n] == FLUID
        x, y, z = state.x[:n][fluid], state.y[:n][fluid], state.z[:n][fluid]
        vx, vy, vz = state.vx[:n][fluid], state.vy[:n][fluid], state.vz[:n][fluid]
        volume = state.mass[:n][fluid] / state.rho[:n][fluid]
        rho = state.rho[:n][fluid]
        c, D, dp = self.centreline, self.diameter, self.dp
        s, eta, zeta = c.locate(x, y, z)
        order = np.argsort(s)
        s_sorted = s[order]
        count = len(self.sections)
        surface = np.full((count, 2), np.nan)
        crown = np.zeros(count)
        depth = np.full(count, np.nan)
        dry_arc = np.full(count, math.pi * D / dp)
        discharge = np.zeros(count)
        energy = np.full(count, np.nan)
        half_band = 0.5 * BAND_DP * dp
        colour_band = COLOUR_BAND_H * self.h
        for k, sec in enumerate(self.sections):
            lo, hi = np.searchsorted(s_sorted, [sec.s - half_band, sec.s + half_band])
            idx = order[lo:hi]
            if len(idx) == 0:
                continue
            e, zt = eta[idx], zeta[idx]
            radius = np.hypot(e, zt - 0.5 * D)
            near_wall = radius >= 0.5 * D - WALL_BAND_DP * dp
            for side, on_side in enumerate((e > 0.0, e < 0.0)):
                band = near_wall & on_side
                if band.any():
                    surface[k, side] = zt[band].max() + 0.5 * dp
            phi = np.degrees(np.abs(np.arctan2(e, 0.5 * D - zt)))  # 0 at the invert, 180 at the crown
            at_crown = near_wall & (phi >= 180.0 - CROWN_HALF_ANGLE_DEG)
            crown[k] = float(np.count_nonzero(at_crown) >= CROWN_MIN_PARTICLES)
            around = np.arctan2(e[near_wall], 0.5 * D - zt[near_wall])
            dry_arc[k] = largest_dry_arc(around) * 0.5 * D / dp
            x0, y0, tx, ty, _, _ = c.frame(sec.s)
            z_inv = float(c.invert_z(sec.s))
            lo_c, hi_c = np.searchsorted(s_sorted, [sec.s - colour_band, sec.s + colour_band])
            near = order[lo_c:hi_c]
            profile = colour_profile(x[near], y[near], z[near], volume[near], float(x0), float(y0),
                                     self.levels + z_inv, self.h, self.sigma)
            depth[k] = colour_surface_level(profile, self.levels)
            weight = c.area_weight(s[idx], e) * volume[idx]
            u = vx[idx] * float(tx) + vy[idx] * float(ty)
            flux = weight * u
            discharge[k] = flux.sum() / (2.0 * half_band)
            head = (z[idx] + self._pressure_head(rho[idx])
                    + (vx[idx] ** 2 + vy[idx] ** 2 + vz[idx] ** 2) / (2.0 * self.gravity))
            if flux.sum() > 0.0:
                energy[k] = float((flux * head).sum() / flux.sum()) - z_inv
        return {"surface_elevation": surface, "crown_wetted": crown, "depth": depth,
                "discharge": discharge, "specific_energy": energy, "dry_arc_dp": dry_arc}

    def section_particles(self, state, k: int) -> dict[str, np.ndarray]:
        """The fluid particles in section k's band: (eta, zeta) in the cross-section and the
        velocity along the centreline, for cross-section pictures."""
        n = state.n_active
        fluid = state.kind[:n] == FLUID
        x, y, z = state.x[:n][fluid], state.y[:n][fluid], state.z[:n][fluid]
        s, eta, zeta = self.centreline.locate(x, y, z)
        inside = np.abs(s - self.sections[k].s) < 0.5 * BAND_DP * self.dp
        _, _, tx, ty, _, _ = self.centreline.frame(self.sections[k].s)
        u = state.vx[:n][fluid][inside] * float(tx) + state.vy[:n][fluid][inside] * float(ty)
        return {"eta": eta[inside], "zeta": zeta[inside], "u": u}

    def leaked(self, state) -> int:
        """Fluid particles outside the pipe wall (beyond the first wall layer), i.e. leaks."""
        n = state.n_active
        fluid = state.kind[:n] == FLUID
        s, eta, zeta = self.centreline.locate(state.x[:n][fluid], state.y[:n][fluid], state.z[:n][fluid])
        inside_reach = (s >= self.centreline.s_inflow) & (s <= self.centreline.s_outflow)
        outside = np.hypot(eta, zeta - 0.5 * self.diameter) > 0.5 * self.diameter + 0.5 * self.dp
        return int(np.count_nonzero(outside & inside_reach))
