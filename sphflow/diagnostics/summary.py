"""What a conduit run's probe record says over its averaging window: class, wave angles, means, xi.

One function for the runner (at the end of a run) and for the steady-window replay
(:mod:`.steady_replay`, the same record read again with another window), so that both derive
a run's results the same way. The averaging window is the steady window, or, for a run that
never became steady, its last two windows (the class rules then ask for decisive evidence).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from .classify import UNSTABLE, classify
from .loss import bend_loss, bend_loss_std_error, bend_loss_warning


@dataclass(frozen=True)
class WindowResults:
    flow_class: int
    angles: dict
    """beta_crown and beta_invert [deg], NaN where not reached (see classify)."""
    evidence: dict
    mean_surface: np.ndarray
    """(section, band) steady mean surface elevation [m]; NaN when not steady."""
    mean_energy: np.ndarray
    gauge_mean: float
    discharge_mean: float
    xi: float
    xi_std_error: float
    """batch-means standard error of xi (sphflow.diagnostics.loss); NaN where xi is."""


def averaging_window(n_samples: int, steady: slice | None, window: int) -> slice:
    """The steady window, else the last 2 x ``window`` samples."""
    return steady if steady is not None else slice(max(0, n_samples - 2 * window), n_samples)


def window_results(*, arrays: Mapping[str, np.ndarray], gauge_discharge: np.ndarray, steady: slice | None,
                   window: int, theta_deg: np.ndarray, section_kind: np.ndarray, s: np.ndarray, gauge: int,
                   h0: float, diameter: float, dp: float, t_end: float, invert_z: Callable[[np.ndarray], np.ndarray],
                   mean_velocity: float, gravity: float, failure: str = "", leaked: int = 0,
                   entered: int = 1) -> WindowResults:
    """Classify the record and average it over its averaging window.

    ``arrays``: the recorder's series (time, surface_elevation, crown_wetted, gauge_depth,
    specific_energy, and dry_arc_dp unless the record predates it); ``gauge_discharge`` the gauge section's discharge per sample
    [m^3/s]; ``steady`` the steady window or None; ``window`` samples per steady window;
    ``invert_z`` the centreline's invert elevation at s [m]; ``mean_velocity`` V0 = Q/A(h0).
    """
    n_samples = len(arrays["time"])
    span = averaging_window(n_samples, steady, window)
    flow_class, angles, evidence = classify(
        window=span, theta_deg=theta_deg, section_kind=section_kind, crown_wetted=arrays["crown_wetted"],
        surface_elevation=arrays["surface_elevation"], gauge_depth=arrays["gauge_depth"], h0=h0,
        diameter=diameter, dp=dp, dry_arc_dp=arrays.get("dry_arc_dp"), steady=steady is not None, t_end=t_end,
        failure=failure, leaked=leaked, entered=entered)

    def mean(name):
        values = arrays[name][span]
        if values.size == 0 or steady is None:
            return np.full(values.shape[1:], np.nan)
        with warnings.catch_warnings():  # a dry wall band is NaN throughout: its mean is NaN, as meant
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanmean(np.where(np.isfinite(values), values, np.nan), axis=0)

    mean_surface = mean("surface_elevation")
    mean_energy = mean("specific_energy")
    gauge_mean = float(mean("gauge_depth")) if n_samples else math.nan
    gauge_q = np.asarray(gauge_discharge, dtype=np.float64)[span]
    discharge_mean = float(np.mean(gauge_q)) if steady is not None and gauge_q.size else math.nan
    heads = mean_energy + invert_z(s)
    downstream = np.flatnonzero(section_kind == "downstream")
    xi = xi_std_error = math.nan
    if len(downstream) and flow_class != UNSTABLE:
        up, down = int(gauge), int(downstream[-1])
        xi = bend_loss(float(heads[up]), float(heads[down]), mean_velocity, gravity)
        if math.isfinite(xi):
            energy = arrays["specific_energy"][span]
            xi_std_error = bend_loss_std_error(energy[:, up] - energy[:, down], mean_velocity, gravity)
        evidence["xi_sections"] = [up, down]
        xi_warning = bend_loss_warning(xi, xi_std_error)
        if xi_warning:
            evidence["xi_warning"] = xi_warning
    return WindowResults(int(flow_class), angles, evidence, mean_surface, mean_energy, gauge_mean, discharge_mean,
                         xi, xi_std_error)
