"""Geometry of a circular conduit along a straight-arc-straight centreline.

Conventions: the upstream reach lies along +x with its invert at z = 0
at the inflow section; the bend turns towards +y in the horizontal plane about the centre
(0, R); s is the arc length along the centreline from the bend start (negative upstream).
A cross-section point is (eta, zeta): eta the horizontal offset from the centreline, positive
towards the bend centre (the inner side), zeta the height above the local invert. Around the
pipe, phi is measured from the invert (0) through the inner side (90 deg) to the crown (180
deg) and the outer side (270 deg).

Particles sit on lattices of spacing dp: cross-sections are square lattices in (eta, zeta);
along the conduit, slices are dp apart on the straights and, in the bend, each line of
particles at offset eta gets its own spacing (R - eta) dTheta ~ dp, so the outer and the inner
wall are resolved alike and the last straight slice meets the first bend slice dp apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Centreline:
    """Straight reach, circular arc, straight reach; lengths in m, angle in rad."""

    upstream_length: float
    bend_radius: float
    deflection_rad: float
    downstream_length: float
    slope: float = 0.0
    """Bottom slope S (drop per unit length of centreline, > 0 falling downstream)."""

    @property
    def s_inflow(self) -> float:
        return -self.upstream_length

    @property
    def arc_length(self) -> float:
        return self.bend_radius * self.deflection_rad

    @property
    def s_outflow(self) -> float:
        return self.arc_length + self.downstream_length

    def invert_z(self, s):
        """Invert elevation at arc length s [m]."""
        return -self.slope * (np.asarray(s, dtype=np.float64) - self.s_inflow)

    def frame(self, s):
        """Centreline point (x, y), unit tangent (tx, ty) and inner normal (nx, ny) at s."""
        s = np.asarray(s, dtype=np.float64)
        R, theta_end = self.bend_radius, self.deflection_rad
        theta = np.clip(s / R, 0.0, theta_end)
        # Inside the arc the point is on the circle; outside, extend the end tangents.
        x = R * np.sin(theta)
        y = R * (1.0 - np.cos(theta))
        before = s < 0.0
        after = s > self.arc_length
        x = np.where(before, s, x)
        extra = s - self.arc_length
        x = np.where(after, R * math.sin(theta_end) + extra * math.cos(theta_end), x)
        y = np.where(after, R * (1.0 - math.cos(theta_end)) + extra * math.sin(theta_end), y)
        y = np.where(before, 0.0, y)
        tx, ty = np.cos(theta), np.sin(theta)
        return x, y, tx, ty, -ty, tx

    def to_world(self, s, eta, zeta):
        """World coordinates of cross-section points (s, eta, zeta)."""
        x, y, _, _, nx, ny = self.frame(s)
        eta = np.asarray(eta, dtype=np.float64)
        return x + eta * nx, y + eta * ny, self.invert_z(s) + np.asarray(zeta, dtype=np.float64)

    def locate(self, x, y, z):
        """(s, eta, zeta) of world points near the conduit (vectorised).

        Each point is placed on the reach whose local frame puts it nearest the centreline,
        so the map is right for every point within the pipe as long as R exceeds its radius.
        """
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        R, theta_end, arc = self.bend_radius, self.deflection_rad, self.arc_length
        # Upstream reach.
        s_up, eta_up = x, y
        ok_up = x <= 0.0
        # Bend: angle about the centre (0, R), measured from the bend start.
        theta = np.arctan2(x, R - y)
        s_bend = R * theta
        eta_bend = R - np.hypot(x, y - R)
        ok_bend = (theta >= 0.0) & (theta <= theta_end)
        # Downstream reach.
        x1, y1 = R * math.sin(theta_end), R * (1.0 - math.cos(theta_end))
        t1 = (math.cos(theta_end), math.sin(theta_end))
        along = (x - x1) * t1[0] + (y - y1) * t1[1]
        s_down = arc + along
        eta_down = -(x - x1) * t1[1] + (y - y1) * t1[0]
        ok_down = along >= 0.0
        big = np.inf
        d_up = np.where(ok_up, np.abs(eta_up), big)
        d_bend = np.where(ok_bend, np.abs(eta_bend), big)
        d_down = np.where(ok_down, np.abs(eta_down), big)
        choice = np.argmin(np.stack([d_up, d_bend, d_down]), axis=0)
        s = np.choose(choice, [s_up, s_bend, s_down])
        eta = np.choose(choice, [eta_up, eta_bend, eta_down])
        zeta = np.asarray(z, dtype=np.float64) - self.invert_z(s)
        return s, eta, zeta

    def area_weight(self, s, eta):
        """Cross-section area per unit volume of a particle at (s, eta) in a band ds of centreline.

        In the bend a particle at offset eta spans (R - eta)/R times the centreline length, so
        its share of the cross-section is R / (R - eta); on the straights it is 1.
        """
        s = np.asarray(s, dtype=np.float64)
        in_bend = (s > 0.0) & (s < self.arc_length)
        return np.where(in_bend, self.bend_radius / (self.bend_radius - np.asarray(eta)), 1.0)


# --------------------------------------------------------------------------- cross-sections


def wall_ring(diameter: float, dp: float, layers: int) -> np.ndarray:
    """Cross-section points (eta, zeta) of the wall: ``layers`` rings spaced dp outside the surface.

    Ring k has radius D/2 + (k + 1/2) dp and round(2 pi r / dp) points, so the spacing along
    each ring is dp to within half a point; alternate rings are staggered by half a spacing.
    """
    points = []
    for k in range(layers):
        r = 0.5 * diameter + (k + 0.5) * dp
        count = max(8, int(round(2.0 * math.pi * r / dp)))
        phi = (np.arange(count) + 0.5 * (k % 2)) * (2.0 * math.pi / count)
        points.append(np.stack([r * np.sin(phi), 0.5 * diameter - r * np.cos(phi)], axis=1))
    return np.concatenate(points)


def water_column(diameter: float, dp: float, depth: float, offset: float) -> np.ndarray:
    """Cross-section lattice (eta, zeta) of a water column of top ``depth`` in the pipe.

    ``offset`` is the distance from the first wall layer (radius D/2 + dp/2) to the column: dp
    is the ordinary lattice (fluid and wall dp apart), 2 dp the reference paper's buffer default. Rows sit
    at zeta = offset - dp/2 + j dp and the top row's upper half-cell stays below ``depth``.
    """
    reach = 0.5 * diameter + 0.5 * dp - offset  # largest distance from the pipe axis
    n_half = int(math.floor(reach / dp + 0.5)) + 1
    eta = (np.arange(-n_half, n_half) + 0.5) * dp
    zeta = offset - 0.5 * dp + np.arange(int(math.ceil(diameter / dp)) + 1) * dp
    E, Z = np.meshgrid(eta, zeta, indexing="ij")
    E, Z = E.ravel(), Z.ravel()
    keep = (np.hypot(E, Z - 0.5 * diameter) <= reach + 1e-9 * dp) & (Z + 0.5 * dp <= depth + 1e-9 * dp)
    return np.stack([E[keep], Z[keep]], axis=1)


# --------------------------------------------------------------------------- along the conduit


def straight_stations(s_start: float, s_end: float, dp: float) -> np.ndarray:
    """Slice positions dp apart (to within the rounding of the reach length), half a step in."""
    count = max(1, int(round((s_end - s_start) / dp)))
    step = (s_end - s_start) / count
    return s_start + (np.arange(count) + 0.5) * step


def sweep_section(centreline: Centreline, section: np.ndarray, s_start: float, s_end: float,
                  dp: float) -> np.ndarray:
    """World points of a cross-section pattern swept from s_start to s_end (may span the bend).

    Each point of the pattern gets its own stations: dp apart on the straights and, inside the
    arc, (R - eta) dTheta ~ dp apart at its offset eta. Returns (n, 3) world coordinates.
    """
    arc = centreline.arc_length
    R = centreline.bend_radius
    out = []
    pieces = []
    if s_start < 0.0:
        pieces.append(("straight", s_start, min(s_end, 0.0)))
    if s_end > 0.0 and s_start < arc:
        pieces.append(("arc", max(s_start, 0.0), min(s_end, arc)))
    if s_end > arc:
        pieces.append(("straight", max(s_start, arc), s_end))
    for kind, a, b in pieces:
        if b - a <= 1e-12:
            continue
        if kind == "straight":
            stations = straight_stations(a, b, dp)
            S = np.repeat(stations, len(section))
            E = np.tile(section[:, 0], len(stations))
            Z = np.tile(section[:, 1], len(stations))
        else:
            S_list, E_list, Z_list = [], [], []
            dtheta = (b - a) / R
            for eta, zeta in section:
                count = max(1, int(round((R - eta) * dtheta / dp)))
                S_list.append(a + (np.arange(count) + 0.5) * (b - a) / count)
                E_list.append(np.full(count, eta))
                Z_list.append(np.full(count, zeta))
            S, E, Z = np.concatenate(S_list), np.concatenate(E_list), np.concatenate(Z_list)
        out.append(np.stack(centreline.to_world(S, E, Z), axis=1))
    return np.concatenate(out) if out else np.zeros((0, 3))


# --------------------------------------------------------------------------- counts without points
#
# The counting twins of wall_ring, water_column and sweep_section: how many points they would
# make, from arithmetic on rows and stations, so that a scene's size is known before anything
# is allocated (sphflow.scenes.estimate). Up to EXACT_LIMIT rows, points or stations they
# follow the builders' lattices row by row and agree with them up to round-off at a row's
# ends; beyond it (spacings no machine could hold) they are area and length over dp.

#: Most rows (or ring points) counted one by one; beyond, the count is an area over dp^2.
EXACT_LIMIT = 1_000_000


def _rounded(x: float) -> float:
    """round(x) as the builders do it, kept a float so that absurd counts overflow to inf."""
    return float(round(x)) if x < 1e15 else float(x)


def ring_count(diameter: float, dp: float, layers: int) -> float:
    """len(wall_ring(diameter, dp, layers)), without the points."""
    total = 0.0
    for k in range(layers):
        r = 0.5 * diameter + (k + 0.5) * dp
        total += max(8.0, _rounded(2.0 * math.pi * r / dp))
    return total


def ring_etas(diameter: float, dp: float, layers: int) -> np.ndarray | None:
    """The eta of every wall-ring point (what the arc stations depend on); None when the ring
    has more than EXACT_LIMIT points."""
    if ring_count(diameter, dp, layers) > EXACT_LIMIT:
        return None
    return wall_ring(diameter, dp, layers)[:, 0]


def column_count(diameter: float, dp: float, depth: float, offset: float) -> float:
    """len(water_column(diameter, dp, depth, offset)), row by row without the points."""
    reach = 0.5 * diameter + 0.5 * dp - offset
    if not reach > 0.0:
        return 0.0
    n_rows = math.ceil(diameter / dp) + 1 if diameter / dp < EXACT_LIMIT else math.inf
    eps = 1e-9 * dp
    if n_rows <= EXACT_LIMIT:
        n_half = math.floor(reach / dp + 0.5) + 1
        zeta = offset - 0.5 * dp + np.arange(n_rows) * dp
        w2 = (reach + eps) ** 2 - (zeta - 0.5 * diameter) ** 2
        per_side = np.floor(np.sqrt(np.clip(w2, 0.0, None)) / dp - 0.5) + 1.0
        per_side = np.where(w2 >= 0.0, np.clip(per_side, 0.0, n_half), 0.0)
        keep = zeta + 0.5 * dp <= depth + eps
        return float(2.0 * per_side[keep].sum())
    # Area of the disc of radius ``reach`` (centre at zeta = D/2) below zeta = depth, over dp^2.
    d = min(max(depth - (0.5 * diameter - reach), 0.0), 2.0 * reach)
    area = reach * reach * math.acos((reach - d) / reach) - (reach - d) * math.sqrt(max(2.0 * reach * d - d * d, 0.0))
    return area / dp / dp


def sweep_count(centreline: Centreline, n_points: float, s_start: float, s_end: float, dp: float,
                eta: np.ndarray | None = None) -> float:
    """len(sweep_section(centreline, section, s_start, s_end, dp)) for a section of ``n_points``
    points, without the points. In the arc each point has its own stations (R - eta) dTheta /
    dp; ``eta`` gives the section's offsets for that, else their mean is taken as zero (a
    section symmetric about the centreline)."""
    arc, R = centreline.arc_length, centreline.bend_radius
    total = 0.0
    pieces = []
    if s_start < 0.0:
        pieces.append(("straight", s_start, min(s_end, 0.0)))
    if s_end > 0.0 and s_start < arc:
        pieces.append(("arc", max(s_start, 0.0), min(s_end, arc)))
    if s_end > arc:
        pieces.append(("straight", max(s_start, arc), s_end))
    for kind, a, b in pieces:
        if b - a <= 1e-12:
            continue
        if kind == "straight":
            total += n_points * max(1.0, _rounded((b - a) / dp))
        elif eta is not None:
            dtheta = (b - a) / R
            total += float(np.maximum(1.0, np.round((R - np.asarray(eta)) * dtheta / dp)).sum())
        else:
            total += n_points * max(1.0, (b - a) / dp)
    return total
