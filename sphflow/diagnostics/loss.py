"""Bend loss coefficient (the paper's Eq. 11) and the surface-profile error CV(RMSE) (the paper's Eq. 13).

xi = (H_u - H_d) / (V_0^2 / 2g), with H the flux-weighted Bernoulli head of a section for a
barotropic fluid, z + (1/g) int dp/rho + V^2/2g (see diagnostics.sections), time-averaged over
the steady window, u the gauge section and d a section downstream of the bend; V_0 = Q/A(h0).

xi's standard error is the batch-means estimate over the same window: the per-sample head
difference H_u - H_d cut into :data:`XI_BATCHES` consecutive batches, the standard deviation of
the batch means over sqrt(batches). Unlike the sample standard deviation over sqrt(samples), it
stays right for correlated samples once a batch outlasts their correlation. The heads of the
bend vary slowly (over 0.1-0.4 s), so the batches are long: 4 of them, 0.1 s each in a 0.4 s
steady window. With 8 batches the kept runs' two steady windows differed by 2.1 times (in
variance) what the standard errors predicted; with 4, by 1.35 times (tests/test_steady_replay.py).
It is what separates a loss the run resolved from one it did not: three 7 mm runs that differ
only at round-off gave xi = 0.0113, 0.0076 and -0.0028 (standard deviation 0.0073), and the
last one's standard error is 0.0066.

CV(RMSE) = sqrt( sum_i (z_i,SPH - z_i,m)^2 / N ) / ( sum_i z_i,m / N ) over the reference
points (the reference paper uses N = 8 sections along the inner wall of the bend). The reference is a CSV
with columns ``theta_deg,z_m`` (bend sections) or ``s_m,z_m`` (positions along the
centreline, for points outside the bend), either measured data or another run's profile.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd


def bend_loss(head_up: float, head_down: float, mean_velocity: float, gravity: float) -> float:
    """xi of the paper's Eq. 11 from two time-averaged heads [m]; NaN when either is missing."""
    if not (math.isfinite(head_up) and math.isfinite(head_down)) or mean_velocity <= 0:
        return math.nan
    return (head_up - head_down) / (mean_velocity**2 / (2.0 * gravity))


#: Batches of the batch-means standard error, and Student's t at 97.5% for their 3 degrees of
#: freedom: xi +- XI_T95 x standard error is a 95% confidence interval.
XI_BATCHES = 4
XI_T95 = 3.1824


def bend_loss_std_error(head_difference: np.ndarray, mean_velocity: float, gravity: float) -> float:
    """Batch-means standard error of xi from the per-sample head difference H_u - H_d [m].

    NaN with fewer than 2 samples per batch, a non-finite sample or V_0 <= 0. Leading samples
    that do not fill a batch are left out, so every batch spans the same time.
    """
    diff = np.asarray(head_difference, dtype=np.float64)
    per_batch = diff.size // XI_BATCHES
    if per_batch < 2 or not np.all(np.isfinite(diff)) or mean_velocity <= 0:
        return math.nan
    batch_means = diff[diff.size - per_batch * XI_BATCHES:].reshape(XI_BATCHES, per_batch).mean(axis=1)
    return float(np.std(batch_means, ddof=1) / math.sqrt(XI_BATCHES)) / (mean_velocity**2 / (2.0 * gravity))


#: What a loss coefficient's interval says (:func:`bend_loss_verdict`).
XI_UNRESOLVED = "unresolved"
XI_GAINED_HEAD = "gained head"


def bend_loss_verdict(xi: float, std_error: float = math.nan) -> str:
    """"" when nothing is wrong with xi; :data:`XI_UNRESOLVED` when its 95% confidence interval
    holds 0; :data:`XI_GAINED_HEAD` when xi < 0 beyond that interval, or with no standard error
    to weigh it by. The rule :func:`bend_loss_warning` words and the report's tables apply."""
    if not math.isfinite(xi):
        return ""
    half_width = XI_T95 * std_error
    if math.isfinite(half_width) and abs(xi) <= half_width:
        return XI_UNRESOLVED
    return XI_GAINED_HEAD if xi < 0 else ""


def bend_loss_warning(xi: float, std_error: float = math.nan) -> str:
    """Why a loss coefficient is not to be believed, or "" when nothing is wrong with it.

    A bend only dissipates head: xi < 0 means the flow gained energy between the two sections,
    which only a numerical error can do. That holds when all of xi's 95% confidence interval is
    below 0, or when there is no standard error to weigh it by. When the interval holds 0 the
    run did not resolve the loss, and the warning says that instead: the run where xi < 0 first
    appeared (the calibration case at dp = 15 mm and Courant 0.7, still stable and helical) gave
    xi = -0.83 with a standard error of 0.53, so not even its sign is established.
    """
    verdict = bend_loss_verdict(xi, std_error)
    half_width = XI_T95 * std_error
    if verdict == XI_UNRESOLVED:
        return (f"xi = {xi:.3g} is not resolved: its 95% confidence interval over the steady window, "
                f"{xi - half_width:.3g} to {xi + half_width:.3g}, holds 0, so this run cannot "
                f"tell its bend loss from none{' (nor that the flow gained head)' if xi < 0 else ''}")
    if verdict == XI_GAINED_HEAD:
        interval = (f" (95% confidence interval {xi - half_width:.3g} to {xi + half_width:.3g})"
                    if math.isfinite(half_width) else "")
        return (f"xi = {xi:.3g} < 0{interval}: the flow gained head through the bend, which no bend does; "
                f"the energy balance of these numerics is suspect")
    return ""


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
    """The paper's Eq. 13; NaN if a point is missing on either side, the shapes differ or the mean is 0."""
    simulated = np.asarray(simulated, dtype=np.float64)
    measured = np.asarray(measured, dtype=np.float64)
    if simulated.shape != measured.shape or len(measured) == 0:
        return math.nan
    if not (np.all(np.isfinite(simulated)) and np.all(np.isfinite(measured))):
        return math.nan
    mean = float(np.mean(measured))
    if mean == 0.0:
        return math.nan
    return float(np.sqrt(np.mean((simulated - measured) ** 2)) / mean)


def profile_at(axis: str, positions: np.ndarray, theta_deg: np.ndarray, s: np.ndarray,
               inner_elevation: np.ndarray) -> np.ndarray:
    """The run's inner-wall elevation interpolated linearly at the reference positions.

    NaN outside the run's sections and next to a section without a value (a dry wall band, or
    no steady window): the profile is never bridged across a gap.
    """
    coord = np.asarray(theta_deg if axis == "theta_deg" else s, dtype=np.float64)
    z = np.asarray(inner_elevation, dtype=np.float64)
    positions = np.asarray(positions, dtype=np.float64)
    placed = np.isfinite(coord)
    if placed.sum() < 2:
        return np.full(len(positions), np.nan)
    order = np.argsort(coord[placed], kind="stable")
    xs, ys = coord[placed][order], z[placed][order]
    gap = ~np.isfinite(ys)
    out = np.interp(positions, xs, np.where(gap, 0.0, ys))
    next_to_gap = np.interp(positions, xs, gap.astype(np.float64)) > 0.0
    out[next_to_gap | (positions < xs[0]) | (positions > xs[-1])] = np.nan
    return out


def profile_cv_rmse(axis: str, positions: np.ndarray, z_ref: np.ndarray, theta_deg: np.ndarray, s: np.ndarray,
                    inner_elevation: np.ndarray) -> tuple[float, str]:
    """(CV(RMSE), reason): the paper's Eq. 13 at the reference points, the run's profile read there.

    The reason is empty when the value is finite and says why it is NaN otherwise.
    """
    positions = np.asarray(positions, dtype=np.float64)
    if len(positions) == 0:
        return math.nan, "reference profile has no points"
    simulated = profile_at(axis, positions, theta_deg, s, inner_elevation)
    if not np.all(np.isfinite(simulated)):
        coord = np.asarray(theta_deg if axis == "theta_deg" else s, dtype=np.float64)
        coord = coord[np.isfinite(coord)]
        if coord.size < 2 or np.any((positions < coord.min()) | (positions > coord.max())):
            return math.nan, f"reference points ({axis}) reach beyond the run's sections"
        return math.nan, "the run's steady mean profile is missing (dry wall band or never steady) next to a reference point"
    value = cv_rmse(simulated, z_ref)
    return value, "" if math.isfinite(value) else "reference profile has missing values or a zero mean"
