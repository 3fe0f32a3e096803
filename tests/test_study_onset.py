"""The adaptive onset search against a synthetic classifier with a known onset curve.

The classifier says helical iff Fr0 > f(h0/D) (tests/test_study_fakes.py: f = 3.6 - 3 h0/D).
The search must end with a no_turning / helical bracket no wider than the tolerance that
contains f(h0/D), so its midpoint is within half the tolerance; it must widen a first bracket
that missed, stop with a reason on choking, unstable, non-monotone results or max_runs, and
through a sweep leave ordinary run files that a rerun reuses.
"""

from __future__ import annotations

import math

import pytest
import xarray as xr

from sphflow.diagnostics.classify import CHOKING, HELICAL, INCONCLUSIVE, NO_TURNING, UNSTABLE
from sphflow.study import load_study, sweep
from sphflow.study.onset import OnsetSearch, OnsetSettings
from sphflow.study.progress import Progress
from test_study_fakes import fake_run, onset_froude
from test_study_spec import HEAD, write_study


def drive(search: OnsetSearch, classify) -> OnsetSearch:
    for _ in range(100):
        asked = search.wanted()
        if not asked:
            break
        for froude in asked:
            search.tell(froude, classify(froude))
    assert search.done
    return search


@pytest.mark.parametrize("eta, guess", [(0.4, 2.9), (0.4, 1.3), (0.6, 1.81), (0.6, 3.5), (0.7, 1.2)])
def test_search_converges_to_the_synthetic_onset(eta, guess):
    settings = OnsetSettings(h0_over_D=(eta,), tolerance=0.05, max_runs=12, froude_min=1.1, froude_max=4.0)
    truth = onset_froude(eta)
    search = drive(OnsetSearch(eta, guess, settings), lambda fr: HELICAL if fr > truth else NO_TURNING)
    result = search.result()
    assert result.status == "converged", result.reason
    assert result.froude_lo < truth <= result.froude_hi
    assert result.froude_hi - result.froude_lo <= settings.tolerance + 1e-12
    assert abs(result.froude_onset - truth) <= settings.tolerance / 2 + 1e-12


def test_first_bracket_asks_for_both_ends_at_once():
    settings = OnsetSettings(h0_over_D=(0.6,), bracket_half_width=0.4)
    search = OnsetSearch(0.6, 2.0, settings)
    assert search.wanted() == [1.6, 2.4]
    assert search.wanted() == []  # nothing new until a result comes back


def test_an_inconclusive_probe_never_bounds_the_bracket_which_stays_open():
    # bisecting [1.6, 2.4] around a true onset at 2.1: the probe at 2.0 cannot establish its class
    settings = OnsetSettings(h0_over_D=(0.6,), tolerance=0.05)
    search = drive(OnsetSearch(0.6, 2.0, settings),
                   lambda fr: INCONCLUSIVE if fr == 2.0 else (HELICAL if fr > 2.1 else NO_TURNING))
    result = search.result()
    assert result.status == "open" and "could not establish its class" in result.reason
    assert (result.froude_lo, result.froude_hi) == (1.6, 2.4)  # the conclusive probes only
    assert (2.0, INCONCLUSIVE) in result.probes


def test_a_probe_that_missed_the_gauge_depth_never_bounds_the_bracket():
    settings = OnsetSettings(h0_over_D=(0.6,), tolerance=0.05)
    search = OnsetSearch(0.6, 2.0, settings)
    for froude in search.wanted():
        search.tell(froude, HELICAL if froude > 2.1 else NO_TURNING)
    (middle,) = search.wanted()
    search.tell(middle, NO_TURNING, gauge_met=False)
    result = search.result()
    assert result.status == "open" and "missed the gauge depth" in result.reason
    assert (result.froude_lo, result.froude_hi) == (1.6, 2.4)


@pytest.mark.parametrize("bad, word", [(CHOKING, "choking"), (UNSTABLE, "unstable")])
def test_choking_or_unstable_ends_the_search_with_a_reason(bad, word):
    settings = OnsetSettings(h0_over_D=(0.6,))
    search = drive(OnsetSearch(0.6, 2.0, settings), lambda fr: bad if fr > 2.2 else NO_TURNING)
    result = search.result()
    assert result.status == "stopped" and word in result.reason and "2.4" in result.reason
    assert math.isnan(result.froude_onset)


def test_non_monotone_classes_and_max_runs_stop_the_search():
    settings = OnsetSettings(h0_over_D=(0.6,))
    flipped = drive(OnsetSearch(0.6, 2.0, settings), lambda fr: HELICAL if fr < 2.0 else NO_TURNING)
    assert flipped.status == "stopped" and "not monotone" in flipped.reason
    tight = OnsetSettings(h0_over_D=(0.6,), tolerance=1e-3, max_runs=4)
    short = drive(OnsetSearch(0.6, 2.0, tight), lambda fr: HELICAL if fr > 1.9 else NO_TURNING)
    assert short.status == "stopped" and "max_runs = 4" in short.reason and len(short.known) == 4
    never = drive(OnsetSearch(0.6, 2.0, settings), lambda fr: NO_TURNING)
    assert never.status == "stopped" and "no helical flow up to froude_max" in never.reason


ONSET_STUDY = HEAD + """
    [onset]
    h0_over_D = [0.4, 0.6]
    tolerance = 0.05
    max_runs = 12
    froude_max = 3.6
"""


def test_onset_sweep_converges_and_a_rerun_computes_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("SPHFLOW_FAKE_SLEEP", "0")
    ledger = tmp_path / "ledger.txt"
    monkeypatch.setenv("SPHFLOW_FAKE_LEDGER", str(ledger))
    study = load_study(write_study(tmp_path, ONSET_STUDY))
    out = tmp_path / "results"
    result = sweep(study, out, run_function=fake_run, progress=Progress("t", stream=_Sink()))
    assert result.exit_code == 0
    for r in result.onset:
        truth = onset_froude(r.h0_over_D)
        assert r.status == "converged", r.reason
        assert abs(r.froude_onset - truth) <= 0.025 + 1e-9
        assert "approximate" in r.first_guess_note
    calls = ledger.read_text().splitlines()
    assert len(calls) == sum(len(r.probes) for r in result.onset)

    onset = xr.open_dataset(out / "t" / "onset.nc")
    assert list(onset.h0_over_D.values) == [0.4, 0.6]
    assert "APPROXIMATE" in onset.screening_froude.attrs["long_name"]
    assert onset.sizes["probe"] == len(calls) and all(len(i) == 12 for i in onset.probe_run_id.values)
    study_file = xr.open_dataset(out / "t" / "study.nc")
    assert study_file.sizes["run"] == len(calls)
    assert {"scene__h0_over_D", "scene__froude"} <= set(study_file.coords)

    again = sweep(study, out, run_function=fake_run, progress=Progress("t", stream=_Sink()))
    assert ledger.read_text().splitlines() == calls  # every probe came from disk
    assert [r.froude_onset for r in again.onset] == [r.froude_onset for r in result.onset]


def test_onset_sweep_reports_choking_and_invalid_probes(tmp_path, monkeypatch):
    monkeypatch.setenv("SPHFLOW_FAKE_SLEEP", "0")
    body = HEAD + """
        [scene]
        buffer_offset_dp = 5.0     # the fake run function calls every run at this offset choking
        [onset]
        h0_over_D = [0.6]
    """
    result = sweep(load_study(write_study(tmp_path, body)), tmp_path / "out", run_function=fake_run,
                   progress=Progress("t", stream=_Sink()))
    (r,) = result.onset
    assert r.status == "stopped" and "choking" in r.reason
    # a bracket that must widen past what the speed of sound allows ends with that reason
    fast = HEAD + "[onset]\nh0_over_D = [0.4]\nfroude_min = 1.2\nfroude_max = 8.0\nbracket_half_width = 0.1\n"
    never = sweep(load_study(write_study(tmp_path, fast, "fast.toml")), tmp_path / "out",
                  run_function=_always_calm, progress=Progress("t", stream=_Sink()))
    (r,) = never.onset
    assert r.status == "stopped" and "not a valid run" in r.reason and "sound_speed" in r.reason


def _always_calm(config, run_path, log_path):
    from test_study_fakes import write_valid_run_file

    write_valid_run_file(config, run_path, NO_TURNING)
    return "complete"


class _Sink:
    def write(self, text):
        return len(text)

    def flush(self):
        pass

    def isatty(self):
        return False
