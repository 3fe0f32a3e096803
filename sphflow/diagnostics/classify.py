"""Flow type in the bend (no_turning, helical, choking, unstable) with its evidence.

Decisions use the time series over the averaging window (the steady window, or the last
``fallback_window`` samples when the run never became steady) and are stored with the values
that made them, so that a reader can check every call:

- unstable: the run failed numerically (its reason is kept), or more than LEAK_SHARE of the
  fluid that entered leaked through walls or was removed for a bad density.
- choking: the flow turned pressurised and a jump moved upstream: the mean gauge depth rose
  above h0 (1 + CHOKE_GAUGE_RISE) + 2 dp, or a section upstream of the bend ran full (crown
  wetted in at least CROWN_SHARE of the samples with both walls' mean elevation at least
  D - 2 dp). Inside the bend a full-looking section is not evidence of choking: helical flow
  climbs the outer wall, crosses the crown and runs down the inner wall, which wets both wall
  bands and the crown while the pipe is far from full.
- helical: the outer-wall wave reaches the crown: in some bend section the crown is wetted in
  at least CROWN_SHARE of the samples. beta is the angle of the first such section from the
  bend start (the seed's Fig. 7 location, beta = 22.5 deg in the calibration experiment).
- no_turning: otherwise.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

FLOW_CLASSES = ("no_turning", "helical", "choking", "unstable")
NO_TURNING, HELICAL, CHOKING, UNSTABLE = range(4)

LEAK_SHARE = 0.01
"""Share of the entered fluid that may leak or be removed before a run counts as unstable."""
CHOKE_GAUGE_RISE = 0.25
"""Relative rise of the gauge depth above h0 that means a jump has moved upstream."""
CROWN_SHARE = 0.5
"""Share of the averaging window in which a section's crown must be wetted to count."""


def classify(*, window: slice, theta_deg: np.ndarray, section_kind: np.ndarray, crown_wetted: np.ndarray,
             surface_elevation: np.ndarray, gauge_depth: np.ndarray, h0: float, diameter: float, dp: float,
             failure: str = "", leaked: int = 0, entered: int = 1) -> tuple[int, float, dict]:
    """Return (flow_class, beta_deg, evidence)."""
    evidence: dict = {"window_samples": [window.start, window.stop]}
    if failure:
        evidence["failure_reason"] = failure
        return UNSTABLE, math.nan, evidence
    share = leaked / max(entered, 1)
    evidence["leaked_share"] = share
    if share > LEAK_SHARE:
        evidence["reason"] = f"{leaked} of {entered} fluid particles leaked or were removed (> {LEAK_SHARE:.0%})"
        return UNSTABLE, math.nan, evidence

    crown = np.asarray(crown_wetted[window], dtype=np.float64)
    crown_share = crown.mean(axis=0) if crown.size else np.zeros(len(theta_deg))
    with warnings.catch_warnings():  # a dry wall band is NaN throughout: its mean is NaN, as meant
        warnings.simplefilter("ignore", RuntimeWarning)
        elevation = np.nanmean(surface_elevation[window], axis=0) if surface_elevation[window].size else \
            np.full((len(theta_deg), 2), np.nan)
        gauge = float(np.nanmean(gauge_depth[window])) if np.isfinite(gauge_depth[window]).any() else math.nan
    evidence["gauge_depth_mean"] = gauge
    evidence["crown_share"] = {f"{k}": round(float(v), 4) for k, v in enumerate(crown_share)}

    limit = h0 * (1.0 + CHOKE_GAUGE_RISE) + 2.0 * dp
    if math.isfinite(gauge) and gauge > limit:
        evidence["reason"] = f"gauge depth {gauge:.4g} m > {limit:.4g} m: a jump moved upstream"
        return CHOKING, math.nan, evidence
    full = (crown_share >= CROWN_SHARE) & np.all(elevation >= diameter - 2.0 * dp, axis=1)
    upstream = np.isin(section_kind, ("gauge", "upstream"))
    if np.any(full & upstream):
        k = int(np.flatnonzero(full & upstream)[0])
        evidence["reason"] = f"section {k} runs full (crown wetted {crown_share[k]:.0%} of the time, both walls at the crown)"
        evidence["section"] = k
        return CHOKING, math.nan, evidence

    bend = np.flatnonzero(np.asarray(section_kind) == "bend")
    reached = [k for k in bend if crown_share[k] >= CROWN_SHARE]
    if reached:
        k = int(min(reached, key=lambda j: theta_deg[j]))
        evidence["reason"] = f"crown wetted {crown_share[k]:.0%} of the time at theta = {theta_deg[k]:g} deg"
        evidence["section"] = k
        return HELICAL, float(theta_deg[k]), evidence
    outer = elevation[bend, 1] if len(bend) else np.array([])
    if np.isfinite(outer).any():
        k = int(bend[np.nanargmax(outer)])
        evidence["reason"] = (f"outer-wall wave peaks at {np.nanmax(outer):.4g} m at theta = {theta_deg[k]:g} deg, "
                              f"below the crown (D = {diameter:g} m)")
        evidence["section"] = k
    return NO_TURNING, math.nan, evidence
