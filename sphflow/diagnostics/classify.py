"""Flow type in the bend (no_turning, helical, choking, unstable, inconclusive) with its evidence.

Decisions use the time series over the averaging window (the steady window, or the last two
steady-window lengths of samples when the run never became steady) and are stored with the
values that made them, so that a reader can check every call:

- unstable: the run failed numerically (its reason is kept), or more than LEAK_SHARE of the
  fluid that entered leaked through walls or was removed for a bad density.
- choking: the flow turned pressurised and a jump moved upstream: the mean gauge depth rose
  above h0 (1 + CHOKE_GAUGE_RISE) + 2 dp, or a section upstream of the bend ran full (crown
  wetted in at least CROWN_SHARE of the samples with both walls' mean elevation at least
  D - 2 dp). Inside the bend a full-looking section is not evidence of choking: helical flow
  climbs the outer wall, crosses the crown and runs down the inner wall, which wets both wall
  bands and the crown while the pipe is far from full.
- helical: the outer-wall wave reaches the crown in the bend (beta_crown is defined; rules in
  sphflow.diagnostics.wave_angle). The wave that crossed the crown comes down the inner side
  where the wetted perimeter closes: beta_invert, the reference paper's beta (its Fig. 7,
  22.5 deg in the calibration experiment), which may lie past the bend's last section.
- no_turning: otherwise.
- inconclusive: a run that never became steady, unless its evidence is decisive without a
  steady window. Decisive are a numerical failure or leaks (unstable), a jump upstream or a
  full upstream section over the last window (choking: the inflow can only have been
  drowned), and a helical wave that is there throughout the last window: the outer wall
  reaches the crown in at least SHARE of the samples of each half of it, at a bend section
  at least DECISIVE_MARGIN_SECTIONS sections before the bend's last one, so that a front
  still travelling through the bend, or a splash, does not count. A no_turning verdict is
  never decisive without a steady window: the wave may still be growing.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from .wave_angle import SHARE, crown_reach_share, first_bend_angle, wave_angles

#: Flow classes; the index is the value stored in a run file's ``flow_class`` (its CF
#: ``flag_values`` / ``flag_meanings``). This is the one definition of the vocabulary: the run
#: and study files, the sweep, the onset search and the report import it from here.
FLOW_CLASSES = ("no_turning", "helical", "choking", "unstable", "inconclusive")
NO_TURNING, HELICAL, CHOKING, UNSTABLE, INCONCLUSIVE = range(5)
#: Classes that answer the question a run asks (the others say why it could not).
CONCLUSIVE_CLASSES = (NO_TURNING, HELICAL, CHOKING)
#: Their names, for tables that hold names rather than codes.
CONCLUSIVE_NAMES = tuple(FLOW_CLASSES[code] for code in CONCLUSIVE_CLASSES)
#: What :func:`class_name` says for a value that is no flow class (NaN, None, a run without one).
NO_RESULT = "no result"


def class_name(value) -> str:
    """The name of a flow-class code (0 -> "no_turning" ... 4 -> "inconclusive"); :data:`NO_RESULT`
    for None, NaN, a non-integer or an integer outside the vocabulary."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        return NO_RESULT
    if not math.isfinite(number) or not number.is_integer() or not 0 <= int(number) < len(FLOW_CLASSES):
        return NO_RESULT
    return FLOW_CLASSES[int(number)]


DECISIVE_MARGIN_SECTIONS = 2
"""Sections before the bend's last one that a helical wave must reach the crown at to be
decisive without a steady window."""

LEAK_SHARE = 0.01
"""Share of the entered fluid that may leak or be removed before a run counts as unstable."""
CHOKE_GAUGE_RISE = 0.25
"""Relative rise of the gauge depth above h0 that means a jump has moved upstream."""
CROWN_SHARE = 0.5
"""Share of the averaging window in which a section's crown must be wetted to count."""


NO_ANGLES = {"beta_crown": math.nan, "beta_invert": math.nan}


def classify(*, window: slice, theta_deg: np.ndarray, section_kind: np.ndarray, crown_wetted: np.ndarray,
             surface_elevation: np.ndarray, gauge_depth: np.ndarray, h0: float, diameter: float, dp: float,
             dry_arc_dp: np.ndarray | None = None, steady: bool = True, t_end: float = math.nan,
             failure: str = "", leaked: int = 0, entered: int = 1) -> tuple[int, dict, dict]:
    """Return (flow_class, angles, evidence); angles holds beta_crown and beta_invert [deg]
    (NaN where not reached, and for every class but helical). ``steady``: whether ``window``
    is a steady window (else the last samples of a run that never became steady)."""
    evidence: dict = {"window_samples": [window.start, window.stop], "steady": bool(steady)}
    if failure:
        evidence["failure_reason"] = failure
        return UNSTABLE, dict(NO_ANGLES), evidence
    share = leaked / max(entered, 1)
    evidence["leaked_share"] = share
    if share > LEAK_SHARE:
        evidence["reason"] = f"{leaked} of {entered} fluid particles leaked or were removed (> {LEAK_SHARE:.0%})"
        return UNSTABLE, dict(NO_ANGLES), evidence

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
        return CHOKING, dict(NO_ANGLES), evidence
    full = (crown_share >= CROWN_SHARE) & np.all(elevation >= diameter - 2.0 * dp, axis=1)
    upstream = np.isin(section_kind, ("gauge", "upstream"))
    if np.any(full & upstream):
        k = int(np.flatnonzero(full & upstream)[0])
        evidence["reason"] = f"section {k} runs full (crown wetted {crown_share[k]:.0%} of the time, both walls at the crown)"
        evidence["section"] = k
        return CHOKING, dict(NO_ANGLES), evidence

    bend = np.flatnonzero(np.asarray(section_kind) == "bend")
    arcs = None if dry_arc_dp is None else np.asarray(dry_arc_dp[window], dtype=np.float64)
    angles = wave_angles(surface_elevation=np.asarray(surface_elevation[window]), dry_arc_dp=arcs,
                         theta_deg=theta_deg, section_kind=section_kind, diameter=diameter, dp=dp)
    evidence["crown_reach_share"] = {f"{k}": round(float(v), 4) for k, v in enumerate(angles["crown_reach_share"])}
    if angles["closed_share"] is not None:
        evidence["closed_share"] = {f"{k}": round(float(v), 4) for k, v in enumerate(angles["closed_share"])}
    result = {"beta_crown": angles["beta_crown"], "beta_invert": angles["beta_invert"]}
    if math.isfinite(angles["beta_crown"]):
        k = int(bend[np.flatnonzero(theta_deg[bend] == angles["beta_crown"])[0]])
        evidence["section"] = k
        evidence["reason"] = (f"outer wall reaches the crown {angles['crown_reach_share'][k]:.0%} of the time "
                              f"at theta = {theta_deg[k]:g} deg")
        if not steady:
            decisive, why = _helical_is_decisive(surface_elevation[window], theta_deg, bend, diameter, dp)
            if not decisive:
                evidence["reason"] = _not_steady(t_end, why)
                return INCONCLUSIVE, dict(NO_ANGLES), evidence
            evidence["reason"] += f"; decisive without a steady window: {why}"
        return HELICAL, result, evidence
    outer = elevation[bend, 1] if len(bend) else np.array([])
    if np.isfinite(outer).any():
        k = int(bend[np.nanargmax(outer)])
        evidence["reason"] = (f"outer-wall wave peaks at {np.nanmax(outer):.4g} m at theta = {theta_deg[k]:g} deg, "
                              f"below the crown (D = {diameter:g} m)")
        evidence["section"] = k
    if not steady:
        evidence["reason"] = _not_steady(t_end, "no wave at the crown yet, and it may still be growing "
                                                f"({evidence.get('reason', 'no wall data')})")
        return INCONCLUSIVE, dict(NO_ANGLES), evidence
    return NO_TURNING, dict(NO_ANGLES), evidence


def _not_steady(t_end: float, why: str) -> str:
    until = f"by t_end = {t_end:g} s" if math.isfinite(t_end) else "before the run ended"
    return f"never became steady {until}: {why}"


def _helical_is_decisive(surface_elevation, theta_deg, bend, diameter, dp) -> tuple[bool, str]:
    """A crown-reaching wave in both halves of the last window, well inside the bend."""
    samples = np.asarray(surface_elevation)
    half = samples.shape[0] // 2
    if half < 1 or len(bend) <= DECISIVE_MARGIN_SECTIONS:
        return False, "too few samples or bend sections to tell a standing wave from a passing front"
    inside = bend[: len(bend) - DECISIVE_MARGIN_SECTIONS]
    angles = []
    for part in (samples[:half], samples[half:]):
        share = crown_reach_share(part[..., 1], diameter, dp)
        angles.append(first_bend_angle(share, theta_deg, inside, SHARE))
    if all(math.isfinite(a) for a in angles):
        return True, (f"the outer wall reaches the crown at theta = {angles[0]:g} and {angles[1]:g} deg in the "
                      f"two halves of the last window, {DECISIVE_MARGIN_SECTIONS} or more sections before the "
                      f"bend's end")
    return False, ("the outer wall reaches the crown only near the bend's end or only in part of the last "
                   "window: a front still on its way or a splash, not yet a standing wave")
