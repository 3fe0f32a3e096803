"""Steady-state detection on probe time series.

The probes are stationary when the mean over the latest window and the mean over the window
before it differ by less than a tolerance for every probe signal (a signal that is NaN in both
windows, such as a dry wall band, agrees with itself). The tolerance is a fixed part (the
resolution of the signal, about dp for a wall elevation) plus z standard errors of the
difference of the two means, sqrt((s_old^2 + s_new^2) / W), so that a flow whose signals keep
fluctuating (the inner wall under a helical wave) is steady once its means stop drifting
beyond their own sampling noise. The standard error treats the W samples as independent;
they are correlated, so it is an underestimate and the test is stricter than a formal z-test. With W samples per window, the run is
steady at sample k when both windows [k-2W, k-W) and [k-W, k) agree; the steady window, over
which results are averaged, is then [k-2W, k).
"""

from __future__ import annotations

import warnings

import numpy as np


def window_means_agree(signals: np.ndarray, window: int, tolerance, noise_z: float = 0.0) -> bool:
    """signals: (samples, n) array; tolerance: scalar or (n,). True if the last two windows agree."""
    if window < 1 or signals.shape[0] < 2 * window:
        return False
    older = signals[-2 * window:-window]
    newer = signals[-window:]
    with np.errstate(invalid="ignore"):
        older_mean = np.nanmean(older, axis=0) if np.isfinite(older).any() else np.full(signals.shape[1], np.nan)
        newer_mean = np.nanmean(newer, axis=0) if np.isfinite(newer).any() else np.full(signals.shape[1], np.nan)
    # A signal must be NaN (dry) in every sample of both windows or in none of them.
    all_nan = np.isnan(older).all(axis=0) & np.isnan(newer).all(axis=0)
    none_nan = np.isfinite(older).all(axis=0) & np.isfinite(newer).all(axis=0)
    if not np.all(all_nan | none_nan):
        return False
    gap = np.abs(newer_mean - older_mean)
    tol = np.broadcast_to(np.asarray(tolerance, dtype=np.float64), gap.shape)
    if noise_z > 0.0:
        with warnings.catch_warnings():  # all-NaN (dry) signals have no spread; they agree anyway
            warnings.simplefilter("ignore", RuntimeWarning)
            spread = np.sqrt((np.nanvar(older, axis=0) + np.nanvar(newer, axis=0)) / window)
        tol = tol + noise_z * np.where(np.isfinite(spread), spread, 0.0)
    return bool(np.all(all_nan | (gap <= tol)))


def first_steady_sample(signals: np.ndarray, window: int, tolerance, noise_z: float = 0.0, first: int = 0,
                        min_samples: int = 0) -> int | None:
    """Replay :class:`SteadyDetector` over a whole record (samples, n): the number of samples
    after which it first calls the flow steady, or None. ``first`` is the earliest sample the
    steady window may start at (the detector's last ``restart``), ``min_samples`` the fewest
    samples before it may answer. The same test, sample by sample, as the detector makes."""
    for k in range(max(min_samples, first + 2 * window), signals.shape[0] + 1):
        if window_means_agree(signals[first:k], window, tolerance, noise_z):
            return k
    return None


class SteadyDetector:
    """Feed it one signal vector per sample; it says when the last 2 windows agree."""

    def __init__(self, window: int, tolerance, min_samples: int = 0, noise_z: float = 0.0):
        self.window = int(window)
        self.tolerance = tolerance
        self.noise_z = float(noise_z)
        self.min_samples = int(min_samples)
        self.rows: list[np.ndarray] = []
        self.steady_at: int | None = None  # index of the first sample after the steady window
        self.first = 0  # the steady window may not start before this sample

    def add(self, signal) -> bool:
        self.rows.append(np.asarray(signal, dtype=np.float64).ravel())
        if self.steady_at is None and len(self.rows) >= max(self.min_samples, self.first + 2 * self.window):
            if window_means_agree(np.stack(self.rows[self.first:]), self.window, self.tolerance, self.noise_z):
                self.steady_at = len(self.rows)
        return self.steady_at is not None

    def restart(self) -> None:
        """Forget any steadiness so far: the steady window must start at the next sample
        (the inflow was changed, so what came before is not the flow to average)."""
        self.first = len(self.rows)
        self.steady_at = None

    def steady_slice(self) -> slice | None:
        """Sample indices of the steady window, or None if never steady."""
        if self.steady_at is None:
            return None
        return slice(self.steady_at - 2 * self.window, self.steady_at)
