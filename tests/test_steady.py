"""Steady-state detection (sphflow.diagnostics.steady) on signals whose answer is known.

- A stationary signal with fluctuations three times the fixed tolerance (the inner wall under a
  helical wave at fine spacing) is steady with the noise allowance (z = 2) and not with the
  fixed tolerance alone in most windows: the allowance is what lets such a flow count as steady.
- A drifting signal (5 tolerances per window, small noise) is never steady, with or without
  the allowance: the allowance does not excuse drift.
- restart() discards what came before: a step change before it does not block steadiness after.
- A signal that is NaN in some samples of the windows and not in others is not steady.
"""

import numpy as np

from sphflow.diagnostics.steady import SteadyDetector, window_means_agree

W, TOL = 20, 1.0


def feed(detector, values):
    for v in values:
        detector.add([v])
    return detector.steady_at


def test_fluctuating_but_stationary_signal_is_steady_with_the_noise_allowance():
    rng = np.random.default_rng(1)
    signal = 10.0 + 3.0 * TOL * rng.standard_normal(400)
    assert feed(SteadyDetector(W, TOL, noise_z=2.0), signal) is not None
    windows = [signal[k - 2 * W:k, None] for k in range(2 * W, 400, W)]
    plain = sum(window_means_agree(w, W, TOL) for w in windows)
    allowed = sum(window_means_agree(w, W, TOL, noise_z=2.0) for w in windows)
    assert allowed >= 0.9 * len(windows) and plain < allowed


def test_drift_is_never_steady():
    rng = np.random.default_rng(2)
    t = np.arange(400)
    signal = 5.0 * TOL * t / W + 0.5 * TOL * rng.standard_normal(400)
    assert feed(SteadyDetector(W, TOL, noise_z=2.0), signal) is None
    assert feed(SteadyDetector(W, TOL), signal) is None


def test_restart_forgets_the_flow_before_a_change():
    detector = SteadyDetector(W, TOL, noise_z=2.0)
    feed(detector, np.full(30, 0.0))
    detector.restart()
    assert feed(detector, np.full(2 * W - 1, 50.0)) is None
    assert feed(detector, [50.0]) == 30 + 2 * W
    assert detector.steady_slice() == slice(30, 30 + 2 * W)


def test_intermittent_nan_is_not_steady():
    signal = np.ones((2 * W, 1))
    signal[5, 0] = np.nan
    assert not window_means_agree(signal, W, TOL, noise_z=2.0)
    assert window_means_agree(np.full((2 * W, 1), np.nan), W, TOL, noise_z=2.0)
