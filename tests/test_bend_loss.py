"""The bend loss coefficient's standard error (batch means) and the warning it weighs xi by.

The estimator is checked against what it cannot be tuned to: the exact variance of the mean
of independent samples and of an AR(1) process. Tolerances are set by the Monte Carlo's own
spread (stated at each assertion), with a fixed seed.
"""

import math

import numpy as np
import pytest

from sphflow.diagnostics.loss import XI_BATCHES, XI_T95, bend_loss_std_error, bend_loss_warning

GRAVITY = 9.81
V0 = 2.0
HEAD = V0**2 / (2 * GRAVITY)  # xi = head difference / HEAD


def _mean_squared_error(series: np.ndarray) -> float:
    """The mean over replicates of the squared standard error, in head units [m^2]."""
    return float(np.mean([bend_loss_std_error(row, V0, GRAVITY) ** 2 for row in series])) * HEAD**2


def test_independent_samples_give_the_variance_of_the_mean():
    rng = np.random.default_rng(11)
    sigma, n, replicates = 0.003, 40, 4000
    squared = _mean_squared_error(rng.normal(0.0, sigma, (replicates, n)))
    # the batch variance has 3 degrees of freedom: its mean over 4000 replicates has a relative
    # spread of sqrt(2/3/4000) = 1.3%; 5% is four of those
    assert squared == pytest.approx(sigma**2 / n, rel=0.05)


def test_correlated_samples_give_the_variance_of_their_mean_where_the_naive_error_does_not():
    rng = np.random.default_rng(12)
    phi, sigma, n, replicates = 0.6, 1.0, 400, 2000
    noise = rng.normal(0.0, sigma * math.sqrt(1 - phi**2), (replicates, n + 200))
    x = np.zeros_like(noise)
    for k in range(1, noise.shape[1]):
        x[:, k] = phi * x[:, k - 1] + noise[:, k]
    x = x[:, 200:]  # stationary: unit variance
    lags = np.arange(1, n)
    exact = sigma**2 / n * (1 + 2 * np.sum((1 - lags / n) * phi**lags))  # var of the mean of n AR(1) samples
    squared = _mean_squared_error(x)
    # batches of 100 samples against a correlation time of about 4: the estimator's bias is a few
    # percent, its Monte Carlo spread 1.8%; 12% allows both
    assert squared == pytest.approx(exact, rel=0.12)
    naive = float(np.mean(np.var(x, axis=1, ddof=1) / n))
    assert naive < 0.3 * exact  # what the sample standard deviation would claim: 4x too small


def test_the_error_is_in_units_of_the_velocity_head_and_needs_whole_batches():
    diff = np.r_[np.zeros(XI_BATCHES), np.ones(XI_BATCHES)] * 0.01  # batches of 2 samples
    batch_means = diff.reshape(XI_BATCHES, 2).mean(axis=1)
    expected = np.std(batch_means, ddof=1) / math.sqrt(XI_BATCHES) / HEAD
    assert bend_loss_std_error(diff, V0, GRAVITY) == pytest.approx(expected)
    assert bend_loss_std_error(np.r_[5.0, diff], V0, GRAVITY) == pytest.approx(expected)  # a partial batch is left out
    assert math.isnan(bend_loss_std_error(diff[:2 * XI_BATCHES - 1], V0, GRAVITY))
    assert math.isnan(bend_loss_std_error(np.r_[diff[:-1], np.nan], V0, GRAVITY))
    assert math.isnan(bend_loss_std_error(diff, 0.0, GRAVITY))


def test_the_warning_tells_an_unresolved_loss_from_a_gain_of_head():
    assert bend_loss_warning(0.17) == "" and bend_loss_warning(0.0) == "" and bend_loss_warning(math.nan) == ""
    assert bend_loss_warning(0.17, 0.01) == ""
    gained = bend_loss_warning(-0.31, 0.01)  # the whole interval is below 0
    assert "-0.31" in gained and "gained head" in gained and "suspect" in gained
    assert "gained head" in bend_loss_warning(-0.31)  # no standard error to weigh it by
    # the 7 mm calibration run of 2026-12-18: xi = -0.0028, standard error 0.0066
    unresolved = bend_loss_warning(-0.0028, 0.0066)
    assert "not resolved" in unresolved and "suspect" not in unresolved and "nor that the flow gained head" in unresolved
    assert "not resolved" in bend_loss_warning(0.0075, 0.0084)  # a positive loss inside its interval too
    edge = 0.01
    assert "not resolved" in bend_loss_warning(edge * 0.999, edge / XI_T95)
    assert bend_loss_warning(edge * 1.001, edge / XI_T95) == ""
