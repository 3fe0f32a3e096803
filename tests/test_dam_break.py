"""2D dam break of Koshizuka & Oka (1996) against their measured surge front.

What the measurement supports (see the closing note of the solver issue for the numbers):
- up to T = t sqrt(2g/L) = 2 the SPH front is within 10% of the experiment at dp = L/20;
- beyond T ~ 2 the SPH front runs ahead (14% at T = 2.7 at L/20, more at finer spacing).
  Refining converges towards the inviscid solution, and the experiment lags it (gate lift,
  bottom friction), as other WCSPH studies report; this is not tuned away.
Convergence: the front histories at L/10, L/20 and L/40 converge: the max difference between
successive resolutions shrinks by more than 1.5x (observed ~2.8x, order ~1.5).
"""

import numpy as np
import pytest

from sphflow.verification import run_dam_break


@pytest.fixture(scope="module")
def fronts():
    return {d: run_dam_break(divisions=d) for d in (10, 20, 40)}


def test_front_matches_experiment_early(fronts):
    result = fronts[20]
    assert result.max_relative_error(t_max=2.0) < 0.10
    assert result.max_relative_error(t_max=3.0) < 0.20  # documented lag of the experiment


def test_front_history_converges_with_spacing(fronts):
    t = np.arange(0.0, 3.0, 0.05)
    z = {d: np.interp(t, r.history["T"], r.history["Z"]) for d, r in fronts.items()}
    coarse_gap = np.abs(z[10] - z[20]).max()
    fine_gap = np.abs(z[20] - z[40]).max()
    assert fine_gap < coarse_gap / 1.5


def test_front_starts_at_column_and_moves_forward(fronts):
    h = fronts[20].history
    assert h["Z"].iloc[0] == pytest.approx(1.0)
    assert np.all(np.diff(h["Z"]) >= -1e-9)
