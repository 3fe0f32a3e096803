"""pipelines/cross_section_slosh.py: the bend's cross-section under the centrifugal acceleration.

At rest the water of depth h0 = 0.09 m wets the wall over 2 acos(1 - 2 h0/D) = 203.1 deg, so the
dry arc is (360 - 203.1) deg of D/2 = 205.4 mm: at theta = 2.5 deg (t = 9.7 ms) the water has
barely moved, and the probe's dry arc must read that within 2 dp (the arc runs between particle
centres of the wall band). The acceleration points to the outer wall: by 10 deg the outer wall's
water stands higher than the inner's by more than 2 dp, and the script's table and figure are
written. Bad arguments stop with the parameter named before anything runs.
"""

from __future__ import annotations

import math

import pandas as pd
import pytest
from pipeline_scripts import load_pipeline_script


def slosh_module():
    return load_pipeline_script("cross_section_slosh")


def test_the_section_starts_at_the_resting_dry_arc_and_tilts_towards_the_outer_wall(tmp_path, capsys):
    dp, D, h0 = 0.0075, 0.15, 0.09
    assert slosh_module().main(["--dp", str(dp), "--theta-end", "10", "--out", str(tmp_path)]) == 0
    table = pd.read_csv(tmp_path / "slosh.csv")
    assert table.theta_deg.tolist() == [2.5, 5.0, 7.5, 10.0] and (tmp_path / "slosh.png").stat().st_size > 0
    resting = (2 * math.pi - 2 * math.acos(1 - 2 * h0 / D)) * D / 2 * 1000
    assert resting == pytest.approx(205.4, abs=0.1)
    first = table.iloc[0]
    assert abs(first.dry_arc_mm - resting) <= 2 * dp * 1000, first
    last = table.iloc[-1]
    assert last.outer_elevation_m - last.inner_elevation_m > 2 * dp, last
    assert "largest dry arc [mm] against theta" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [(["--dp", "0"], "--dp 0.0 is out of range"),
                                           (["--theta-end", "-1"], "--theta-end -1.0 is out of range")])
def test_bad_arguments_are_refused_before_any_run(tmp_path, capsys, argv, message):
    with pytest.raises(SystemExit) as stop:
        slosh_module().main([*argv, "--out", str(tmp_path / "out")])
    assert stop.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
