"""Bend loss coefficient (seed Eq. 11) and the surface-profile error CV(RMSE) (seed Eq. 13).

xi = (H_u - H_d) / (V_0^2 / 2g), with H the flux-weighted Bernoulli head of a section for a
barotropic fluid, z + (1/g) int dp/rho + V^2/2g (see diagnostics.sections), time-averaged over
the steady window, u the gauge section and d a section downstream of the bend; V_0 = Q/A(h0).

CV(RMSE) = sqrt( sum_i (z_i,SPH - z_i,m)^2 / N ) / ( sum_i z_i,m / N ) over the reference
points (the seed uses N = 8 sections along the inner wall of the bend). The reference is a CSV
with columns ``theta_deg,z_m`` (bend sections) or ``s_m,z_m`` (positions along the
centreline, for points outside the bend), either measured data or another run's profile.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd


def bend_loss(head_up: float, head_down: float, mean_velocity: float, gravity: float) -> float:
    """xi of seed Eq. 11 from two time-averaged heads [m]; NaN when either is missing."""
    if not (math.isfinite(head_up) and math.isfinite(head_down)) or mean_velocity <= 0:
        return math.nan
    return (head_up - head_down) / (mean_velocity**2 / (2.0 * gravity))


def read_reference_profile(path) -> tuple[str, np.ndarray, np.ndarray]:
    """(axis, positions, z) from a reference CSV; axis is 'theta_deg' or 's_m'."""
    path = Path(path)
    try:
        table = pd.read_csv(path)
    except FileNotFoundError:
        raise ValueError(f"reference profile {path} does not exist") from None
    for axis in ("theta_deg", "s_m"):
        if axis in table.columns and "z_m" in table.columns:
            pos = table[axis].to_numpy(dtype=np.float64)
            z = table["z_m"].to_numpy(dtype=np.float64)
            if len(pos) == 0 or not np.all(np.isfinite(pos)) or not np.all(np.isfinite(z)):
                raise ValueError(f"reference profile {path}: columns {axis}, z_m must hold finite numbers")
            return axis, pos, z
    raise ValueError(f"reference profile {path}: expected columns theta_deg,z_m or s_m,z_m; "
                     f"found {', '.join(table.columns)}")


def cv_rmse(simulated: np.ndarray, measured: np.ndarray) -> float:
    """Seed Eq. 13; NaN if any simulated point is missing (a dry wall band)."""
    simulated = np.asarray(simulated, dtype=np.float64)
    measured = np.asarray(measured, dtype=np.float64)
    if simulated.shape != measured.shape or len(measured) == 0 or not np.all(np.isfinite(simulated)):
        return math.nan
    n = len(measured)
    return float(np.sqrt(np.sum((simulated - measured) ** 2) / n) / (np.sum(measured) / n))


def profile_at(axis: str, positions: np.ndarray, theta_deg: np.ndarray, s: np.ndarray,
               inner_elevation: np.ndarray) -> np.ndarray:
    """The run's inner-wall elevation interpolated at the reference positions (NaN outside)."""
    coord = theta_deg if axis == "theta_deg" else s
    ok = np.isfinite(coord) & np.isfinite(inner_elevation)
    if ok.sum() < 2:
        return np.full(len(positions), np.nan)
    order = np.argsort(coord[ok])
    xs, ys = coord[ok][order], inner_elevation[ok][order]
    out = np.interp(positions, xs, ys)
    out[(positions < xs[0]) | (positions > xs[-1])] = np.nan
    return out
