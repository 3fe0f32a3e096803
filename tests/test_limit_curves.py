"""Limit-curve files: the shipped ones load with their citations and no invented data; filled-in
files are drawn on the onset map; malformed files fail with the file, key and problem named."""

import math

import numpy as np
import pandas as pd
import pytest

from sphflow import hydraulics
from sphflow.data import curve_folder
from sphflow.report.limit_curves import BendGeometry, CurveFileError, load_curve, load_curves
from sphflow.report.figures import plt
from sphflow.report.onset_map import plot_onset_map

SEED_BEND = BendGeometry(D=0.15, R=0.45, Theta_deg=45.0)


def _write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_shipped_curves_cite_their_source_and_hold_no_invented_data():
    curves = {c.path.stem: c for c in load_curves(curve_folder())}
    assert set(curves) >= {"screening_knapp_ippen", "kolarevic_2015", "hager_gisonni"}
    kol, hg, scr = curves["kolarevic_2015"], curves["hager_gisonni"], curves["screening_knapp_ippen"]
    assert kol.doi == "10.1080/00221686.2014.932856" and "Journal of Hydraulic Research" in kol.citation
    assert "Hager" in hg.citation and "Gisonni" in hg.citation
    for empty in (kol, hg):
        assert not empty.has_data and empty.evaluate(SEED_BEND) is None
        assert "not drawn" in empty.missing_reason
    assert scr.kind == "screening" and scr.has_data and "approximation" in scr.notes.lower()


def test_screening_curve_is_the_hydraulics_estimate_over_its_range():
    curve = load_curve(curve_folder() / "screening_knapp_ippen.toml")
    x, y = curve.evaluate(SEED_BEND)
    assert x[0] == pytest.approx(0.3) and x[-1] == pytest.approx(0.8)
    expected = hydraulics.screening_onset_froude(0.15, 0.6, 0.45, math.radians(45.0))
    assert np.interp(0.6, x, y) == pytest.approx(expected, rel=1e-9)
    assert curve.evaluate(None) is None  # it needs the bend geometry


def test_filled_in_curves_are_drawn_on_the_onset_map(tmp_path):
    _write(tmp_path, "poly.toml", """
[curve]
name = "test polynomial"
citation = "test data written by the test"
kind = "formula"
notes = "Fr0 = 4 - 3 x"
[formula]
family = "polynomial"
coefficients = [4.0, -3.0]
h0_over_D_range = [0.3, 0.8]
""")
    _write(tmp_path, "pts.toml", """
[curve]
name = "test points"
citation = "test data written by the test"
kind = "points"
notes = "three points"
[points]
h0_over_D = [0.7, 0.3, 0.5]
Fr0 = [1.5, 3.0, 2.0]
""")
    _write(tmp_path, "power.toml", """
[curve]
name = "test power law"
citation = "test data written by the test"
kind = "formula"
notes = "Fr0 = 1.2 x^-0.5"
[formula]
family = "power_law"
a = 1.2
b = -0.5
h0_over_D_range = [0.4, 0.6]
""")
    _write(tmp_path, "empty.toml", """
[curve]
name = "test empty"
citation = "somebody (2099)"
kind = "points"
notes = "not yet"
[points]
h0_over_D = []
Fr0 = []
""")
    curves = load_curves(tmp_path)
    runs = pd.DataFrame({"h0_over_D": [0.5, 0.5], "fr0": [1.5, 2.5], "flow_class_name": ["no_turning", "helical"]})
    fig, ax = plt.subplots()
    ax, notes = plot_onset_map(runs, curves, [SEED_BEND], ax)
    lines = {line.get_label(): line for line in ax.get_lines()}
    poly = lines["test polynomial"]
    np.testing.assert_allclose(poly.get_ydata(), 4.0 - 3.0 * np.asarray(poly.get_xdata()))
    assert poly.get_xdata()[0] == pytest.approx(0.3) and poly.get_xdata()[-1] == pytest.approx(0.8)
    np.testing.assert_allclose(lines["test points"].get_xdata(), [0.3, 0.5, 0.7])  # sorted by h0/D
    np.testing.assert_allclose(lines["test points"].get_ydata(), [3.0, 2.0, 1.5])
    power = lines["test power law"]
    np.testing.assert_allclose(power.get_ydata(), 1.2 * np.asarray(power.get_xdata()) ** -0.5)
    np.testing.assert_allclose(lines["SPH onset boundary (midpoint)"].get_ydata(), [2.0])
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert not any("test empty" in t for t in legend)  # a curve without data is no legend entry
    assert any("test empty" in n and "not drawn" in n for n in notes)
    plt.close(fig)


@pytest.mark.parametrize("body, key, problem", [
    ('[curve]\nname = "x"\ncitation = "c"\nnotes = "n"\n', "curve.kind", "missing"),
    ('[curve]\nname = "x"\ncitation = "c"\nnotes = "n"\nkind = "spline"\n', "curve.kind", "not a known kind"),
    ('[curve]\nname = "x"\ncitation = "c"\nnotes = "n"\nkind = "formula"\n[formula]\nfamily = "exp"\n'
     'coefficients = []\n', "formula.family", "not a known family"),
    ('[curve]\nname = "x"\ncitation = "c"\nnotes = "n"\nkind = "formula"\n[formula]\nfamily = "polynomial"\n'
     'coefficients = ["4 - 3*x"]\nh0_over_D_range = [0.3, 0.8]\n', "formula.coefficients[0]", "finite number"),
    ('[curve]\nname = "x"\ncitation = "c"\nnotes = "n"\nkind = "formula"\n[formula]\nfamily = "polynomial"\n'
     'coefficients = [1.0]\n', "formula.h0_over_D_range", "missing"),
    ('[curve]\nname = "x"\ncitation = "c"\nnotes = "n"\nkind = "formula"\n[formula]\nfamily = "power_law"\n'
     'a = 1.0\nh0_over_D_range = [0.3, 0.8]\n', "formula.b", "missing"),
    ('[curve]\nname = "x"\ncitation = "c"\nnotes = "n"\nkind = "points"\n[points]\nh0_over_D = [0.3]\n'
     'Fr0 = [1.0, 2.0]\n', "points", "must pair up"),
    ('[curve]\nname = "x"\ncitation = "c"\nnotes = "n"\nkind = "points"\n[points]\nh0_over_D = [1.3]\n'
     'Fr0 = [1.0]\n', "points.h0_over_D[0]", "out of range"),
    ('[curve]\nname = "x"\ncitation = ""\nnotes = "n"\nkind = "points"\n[points]\nh0_over_D = []\nFr0 = []\n',
     "curve.citation", "must not be empty"),
    ('[curve]\nname = "x"\ncitation = "c"\nnotes = "n"\nkind = "points"\ncolour = "red"\n[points]\n'
     'h0_over_D = []\nFr0 = []\n', "[curve]", "unknown key(s) colour"),
    ('[curve\n', "", "not valid TOML"),
])
def test_malformed_curve_files_name_file_key_and_problem(tmp_path, body, key, problem):
    path = _write(tmp_path, "bad.toml", body)
    with pytest.raises(CurveFileError) as err:
        load_curve(path)
    message = str(err.value)
    assert str(path) in message and key in message and problem in message


def test_missing_curve_folder_is_an_error(tmp_path):
    with pytest.raises(CurveFileError, match="does not exist"):
        load_curves(tmp_path / "nowhere")
