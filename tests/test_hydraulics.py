"""Tests for sphflow.hydraulics: each check compares with an independent
value (exact geometry, a numerical integral, a hand calculation, or the
defining equation plugged back in)."""

import math

import numpy as np
import pytest

from sphflow import hydraulics as hy

D = 0.15  # pipe diameter of the reference experiments [m]


# --------------------------------------------------------------------------
# calibration case of the reference paper
# --------------------------------------------------------------------------

def test_calibration_case_froude():
    Q, h0 = 22.4e-3, 0.09
    assert h0 / D == pytest.approx(0.6, rel=1e-12)
    Fr0 = hy.froude_number(Q, h0, D)
    # hand: 0.0224 / sqrt(9.81 * 0.15 * 0.09**4) = 0.0224 / 0.0098257 = 2.2797
    assert Fr0 == pytest.approx(2.28, abs=0.01)
    assert hy.discharge_from_froude(Fr0, h0, D) == pytest.approx(Q, rel=1e-12)
    assert hy.froude_number(hy.discharge_from_froude(3.7, h0, D), h0, D) \
        == pytest.approx(3.7, rel=1e-12)


def test_gravity_default():
    assert hy.GRAVITY == 9.81
    Q, h0 = 22.4e-3, 0.09
    assert hy.froude_number(Q, h0, D) == hy.froude_number(Q, h0, D, g=9.81)


def test_uniform_inflow_state_consistent():
    Q, h0 = 22.4e-3, 0.09
    s = hy.uniform_inflow_state(D, h0, hy.froude_number(Q, h0, D))
    assert s.Q == pytest.approx(Q, rel=1e-12)
    assert s.h0_over_D == pytest.approx(0.6, rel=1e-12)
    assert s.V0 * s.A == pytest.approx(Q, rel=1e-12)
    assert s.hydraulic_depth * s.top_width == pytest.approx(s.A, rel=1e-12)
    assert s.F_classical == pytest.approx(
        s.V0 / math.sqrt(9.81 * s.hydraulic_depth), rel=1e-12)
    assert s.F_classical > 1  # supercritical approach flow
    with pytest.raises(Exception):
        s.Q = 1.0  # frozen


# --------------------------------------------------------------------------
# circular-segment geometry
# --------------------------------------------------------------------------

def test_half_full_exact():
    h = D / 2
    assert hy.wetted_angle_rad(h, D) == pytest.approx(math.pi, rel=1e-12)
    assert hy.flow_area(h, D) == pytest.approx(math.pi * D ** 2 / 8, rel=1e-12)
    assert hy.top_width(h, D) == pytest.approx(D, rel=1e-12)
    assert hy.wetted_perimeter(h, D) == pytest.approx(math.pi * D / 2, rel=1e-12)
    assert hy.hydraulic_radius(h, D) == pytest.approx(D / 4, rel=1e-12)
    assert hy.hydraulic_depth(h, D) == pytest.approx(math.pi * D / 8, rel=1e-12)


def test_full_pipe_exact():
    assert hy.wetted_angle_rad(D, D) == pytest.approx(2 * math.pi, rel=1e-12)
    assert hy.flow_area(D, D) == pytest.approx(math.pi * D ** 2 / 4, rel=1e-12)
    assert hy.top_width(D, D) == 0.0
    assert hy.wetted_perimeter(D, D) == pytest.approx(math.pi * D, rel=1e-12)
    assert hy.hydraulic_radius(D, D) == pytest.approx(D / 4, rel=1e-12)
    # documented choice: hydraulic depth is +inf at h = D, no exception
    assert hy.hydraulic_depth(D, D) == math.inf
    assert hy.classical_froude_number(0.01, D, D) == 0.0


def _simpson(f, a, b, n=20000):
    x = np.linspace(a, b, n + 1)
    y = f(x)
    dx = (b - a) / n
    return dx / 3 * (y[0] + y[-1] + 4 * y[1:-1:2].sum() + 2 * y[2:-1:2].sum())


@pytest.mark.parametrize("eta", [0.01, 0.2, 0.5, 0.6, 0.83, 0.97])
def test_area_is_integral_of_chord_width(eta):
    h = eta * D
    # A = int_0^h 2 sqrt(y (D - y)) dy; y = t^2 removes the sqrt(y) endpoint
    # singularity so plain Simpson converges fast
    num = _simpson(lambda t: 2 * np.sqrt(t ** 2 * (D - t ** 2)) * 2 * t,
                   0.0, math.sqrt(h))
    assert hy.flow_area(h, D) == pytest.approx(num, rel=1e-6)


@pytest.mark.parametrize("eta", [0.05, 0.3, 0.5, 0.7, 0.95])
def test_dA_dh_is_top_width(eta):
    h = eta * D
    dh = 1e-6 * D
    dA = (hy.flow_area(h + dh, D) - hy.flow_area(h - dh, D)) / (2 * dh)
    assert dA == pytest.approx(hy.top_width(h, D), rel=1e-6)


def test_perimeter_is_arc_length_and_radius_consistent():
    h = 0.37 * D
    # arc length of the wetted part by summing chord segments of the circle
    phi = hy.wetted_angle_rad(h, D)
    a = np.linspace(-phi / 2, phi / 2, 200001)
    x, y = D / 2 * np.sin(a), -D / 2 * np.cos(a)
    arc = np.hypot(np.diff(x), np.diff(y)).sum()
    assert hy.wetted_perimeter(h, D) == pytest.approx(arc, rel=1e-8)
    assert hy.hydraulic_radius(h, D) == pytest.approx(
        hy.flow_area(h, D) / hy.wetted_perimeter(h, D), rel=1e-12)
    # the free surface lies at height h above the invert: chord end at y
    assert -D / 2 * math.cos(phi / 2) + D / 2 == pytest.approx(h, rel=1e-12)


def test_vectorised_geometry_matches_scalar():
    h = np.array([0.01, 0.05, 0.075, 0.12, 0.15])
    for fn in (hy.wetted_angle_rad, hy.flow_area, hy.top_width,
               hy.wetted_perimeter, hy.hydraulic_radius, hy.hydraulic_depth):
        vec = fn(h, D)
        assert isinstance(vec, np.ndarray)
        np.testing.assert_array_equal(vec, [fn(float(x), D) for x in h])
    assert isinstance(hy.flow_area(0.05, D), float)


def test_supercritical_threshold_gives_unit_froude():
    for eta in (0.1, 0.3, 0.6, 0.8, 0.95):
        fr0_c = hy.supercritical_threshold_fr0(eta)
        s = hy.uniform_inflow_state(D, eta * D, fr0_c)
        assert s.F_classical == pytest.approx(1.0, rel=1e-12)
    # shallow-flow limit: parabolic segment gives (4/3) sqrt(2/3)
    assert hy.supercritical_threshold_fr0(1e-6) == pytest.approx(
        4 / 3 * math.sqrt(2 / 3), rel=1e-5)


# --------------------------------------------------------------------------
# screening estimate (Knapp-Ippen, approximate)
# --------------------------------------------------------------------------

R_BEND = 0.45
THETA = math.radians(45.0)


def test_shock_angle():
    beta = hy.screening_shock_angle_rad(1.0 + 1e-10)
    assert 0 < math.pi / 2 - beta < 1e-4
    assert math.degrees(hy.screening_shock_angle_rad(1.0001)) > 89.0
    assert hy.screening_shock_angle_rad(2.0) == pytest.approx(math.pi / 6, rel=1e-14)


def test_first_maximum_angle_hand_value():
    # b = 0.1 m, R = 0.45 m, beta0 = 30 deg (F = 2):
    # theta0 = arctan(0.1 / (0.5 * tan 30 deg)) = arctan(0.2 sqrt 3)
    #        = arctan(0.34641016) = 0.3334732 rad = 19.1066 deg
    # (series x - x^3/3 + x^5/5 - x^7/7 + x^9/9 - ... by hand)
    theta0 = hy.screening_first_maximum_angle_rad(0.1, 0.45, math.pi / 6)
    assert theta0 == pytest.approx(0.3334732, abs=1e-7)
    assert math.degrees(theta0) == pytest.approx(19.1066, abs=1e-4)
    # at F = 1 the wave front is normal to the flow: no finite maximum angle
    assert hy.screening_first_maximum_angle_rad(0.1, 0.45, math.pi / 2) \
        == pytest.approx(0.0, abs=1e-15)


def test_profile_starts_at_hydraulic_depth():
    s = hy.uniform_inflow_state(D, 0.09, 2.28)
    beta0 = hy.screening_shock_angle_rad(s.F_classical)
    h_start = hy.screening_outer_wall_depth_profile(0.0, s.V0, beta0)
    assert h_start == pytest.approx(s.hydraulic_depth, rel=1e-12)


@pytest.mark.parametrize("Theta_deg", [10.0, 45.0, 90.0, 180.0])
def test_outer_wall_max_equals_dense_profile_max(Theta_deg):
    Theta = math.radians(Theta_deg)
    s = hy.uniform_inflow_state(D, 0.09, 2.28)
    beta0 = hy.screening_shock_angle_rad(s.F_classical)
    theta0 = hy.screening_first_maximum_angle_rad(s.top_width, R_BEND, beta0)
    th = np.linspace(0.0, min(theta0, Theta), 100001)
    prof = hy.screening_outer_wall_depth_profile(th, s.V0, beta0)
    res = hy.screening_outer_wall_depth(D, 0.09, 2.28, R_BEND, Theta)
    assert res.depth == pytest.approx(prof.max(), rel=1e-12)
    assert res.theta_rad == pytest.approx(th[prof.argmax()], abs=1e-4)
    depth, theta = res  # unpacks like a tuple
    assert depth == res.depth and theta == res.theta_rad


def test_outer_wall_max_monotone_in_fr0():
    # the assumption behind the bisection in screening_onset_froude
    for eta in np.linspace(0.05, 0.95, 10):
        fr0_c = hy.supercritical_threshold_fr0(eta)
        fr0 = np.linspace(fr0_c * (1 + 1e-9), 20.0, 4001)
        for R_over_D in (0.51, 1.0, 3.0, 10.0):
            for Theta_deg in (1.0, 22.5, 45.0, 90.0, 180.0):
                hm = hy.screening_outer_wall_depth(
                    D, eta * D, fr0, R_over_D * D, math.radians(Theta_deg)).depth
                assert np.all(np.diff(hm) > 0)


@pytest.mark.parametrize("eta", [0.3, 0.5, 0.6, 0.8])
def test_onset_froude_plugs_back(eta):
    fr0_on = hy.screening_onset_froude(D, eta, R_BEND, THETA)
    assert hy.supercritical_threshold_fr0(eta) < fr0_on < 20.0
    depth = hy.screening_outer_wall_depth(D, eta * D, fr0_on, R_BEND, THETA).depth
    assert depth / D == pytest.approx(1.0, rel=1e-6)
    h0 = eta * D
    assert not hy.screening_predicts_helical(D, h0, fr0_on * (1 - 1e-4), R_BEND, THETA)
    assert hy.screening_predicts_helical(D, h0, fr0_on * (1 + 1e-4), R_BEND, THETA)


def test_onset_froude_independent_of_scale_and_gravity():
    a = hy.screening_onset_froude(D, 0.6, R_BEND, THETA)
    b = hy.screening_onset_froude(10 * D, 0.6, 10 * R_BEND, THETA, g=1.62)
    assert b == pytest.approx(a, rel=1e-10)


def test_onset_froude_nan_cases():
    # D_h > D already at h0/D = 0.9: every supercritical inflow is flagged
    assert math.isnan(hy.screening_onset_froude(D, 0.9, R_BEND, THETA))
    fr0 = hy.supercritical_threshold_fr0(0.9) * 1.001
    assert hy.screening_predicts_helical(D, 0.9 * D, fr0, R_BEND, THETA)
    # crossing above the searched bracket
    fr0_on = hy.screening_onset_froude(D, 0.3, R_BEND, THETA)
    assert math.isnan(hy.screening_onset_froude(D, 0.3, R_BEND, THETA,
                                                fr0_max=0.9 * fr0_on))
    # empty bracket
    assert math.isnan(hy.screening_onset_froude(D, 0.3, R_BEND, THETA,
                                                fr0_max=0.5))


def test_calibration_case_screening():
    Fr0 = hy.froude_number(22.4e-3, 0.09, D)
    res = hy.screening_outer_wall_depth(D, 0.09, Fr0, R_BEND, THETA)
    assert res.depth > D  # the screen flags the calibration case
    assert 0 < res.theta_rad <= THETA
    assert hy.screening_predicts_helical(D, 0.09, Fr0, R_BEND, THETA) is True


# --------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------

def _raises(fn, *args, contains, **kw):
    with pytest.raises(ValueError) as exc:
        fn(*args, **kw)
    msg = str(exc.value)
    for part in contains:
        assert part in msg, msg


@pytest.mark.parametrize("fn", [hy.wetted_angle_rad, hy.flow_area, hy.top_width,
                                hy.wetted_perimeter, hy.hydraulic_radius,
                                hy.hydraulic_depth])
def test_geometry_bad_input(fn):
    _raises(fn, 0.05, -0.15, contains=["D", "-0.15"])
    _raises(fn, 0.05, 0.0, contains=["D = 0"])
    _raises(fn, -0.1, D, contains=["h", "-0.1", "0.15"])
    _raises(fn, 0.0, D, contains=["h = 0 m"])
    _raises(fn, 0.16, D, contains=["h", "0.16", "0.15"])
    _raises(fn, np.array([0.05, 0.17]), D, contains=["h", "0.17"])
    _raises(fn, math.nan, D, contains=["h", "nan"])


def test_froude_bad_input():
    _raises(hy.froude_number, 0.02, -0.1, D, contains=["h0", "-0.1"])
    _raises(hy.froude_number, 0.02, 0.2, D, contains=["h0", "0.2", "0.15"])
    _raises(hy.froude_number, 0.02, 0.09, -1.5, contains=["D", "-1.5"])
    _raises(hy.froude_number, -0.02, 0.09, D, contains=["Q", "-0.02"])
    _raises(hy.froude_number, 0.02, 0.09, D, g=-9.81, contains=["g", "-9.81"])
    _raises(hy.discharge_from_froude, -2.5, 0.09, D, contains=["Fr0", "-2.5"])
    _raises(hy.discharge_from_froude, 2.5, 0.0, D, contains=["h0", "0"])
    _raises(hy.mean_velocity, 0.02, 0.3, D, contains=["h0", "0.3"])
    _raises(hy.uniform_inflow_state, 0.0, 0.09, 2.0, contains=["D", "0"])
    _raises(hy.uniform_inflow_state, D, 0.151, 2.0, contains=["h0", "0.151"])


@pytest.mark.parametrize("eta", [0.0, -0.2, 1.0, 1.3])
def test_ratio_bad_input(eta):
    _raises(hy.supercritical_threshold_fr0, eta, contains=[f"h0_over_D = {eta:g}"])
    _raises(hy.screening_onset_froude, D, eta, R_BEND, THETA,
            contains=[f"h0_over_D = {eta:g}"])


def test_screening_subcritical_raises():
    _raises(hy.screening_shock_angle_rad, 0.9, contains=["F", "0.9", "supercritical"])
    _raises(hy.screening_shock_angle_rad, 1.0, contains=["F = 1", "supercritical"])
    for fn in (hy.screening_outer_wall_depth, hy.screening_predicts_helical):
        _raises(fn, D, 0.09, 0.5, R_BEND, THETA,
                contains=["Fr0", "0.5", "supercritical"])
        # full pipe: top width 0, classical F = 0
        _raises(fn, D, D, 3.0, R_BEND, THETA, contains=["Fr0", "3", "supercritical"])


@pytest.mark.parametrize("fn", [hy.screening_outer_wall_depth,
                                hy.screening_predicts_helical])
def test_screening_bad_input(fn):
    _raises(fn, -0.15, 0.09, 2.3, R_BEND, THETA, contains=["D", "-0.15"])
    _raises(fn, D, -0.09, 2.3, R_BEND, THETA, contains=["h0", "-0.09"])
    _raises(fn, D, 0.19, 2.3, R_BEND, THETA, contains=["h0", "0.19"])
    _raises(fn, D, 0.09, -2.3, R_BEND, THETA, contains=["Fr0", "-2.3"])
    _raises(fn, D, 0.09, 2.3, 0.075, THETA, contains=["R", "0.075"])
    _raises(fn, D, 0.09, 2.3, 0.05, THETA, contains=["R", "0.05"])
    _raises(fn, D, 0.09, 2.3, R_BEND, 0.0, contains=["Theta_rad", "0"])
    _raises(fn, D, 0.09, 2.3, R_BEND, -0.5, contains=["Theta_rad", "-0.5"])
    _raises(fn, D, 0.09, 2.3, R_BEND, 3.5, contains=["Theta_rad", "3.5"])


def test_screening_pi_deflection_allowed():
    res = hy.screening_outer_wall_depth(D, 0.09, 2.3, R_BEND, math.pi)
    assert res.depth > 0


def test_onset_bad_input():
    _raises(hy.screening_onset_froude, -0.15, 0.6, R_BEND, THETA,
            contains=["D", "-0.15"])
    _raises(hy.screening_onset_froude, D, 0.6, 0.07, THETA, contains=["R", "0.07"])
    _raises(hy.screening_onset_froude, D, 0.6, R_BEND, 4.0,
            contains=["Theta_rad", "4"])
    _raises(hy.screening_onset_froude, D, 0.6, R_BEND, THETA, fr0_max=-1.0,
            contains=["fr0_max", "-1"])


def test_low_level_screening_bad_input():
    _raises(hy.screening_first_maximum_angle_rad, -0.1, 0.45, 0.5,
            contains=["b", "-0.1"])
    _raises(hy.screening_first_maximum_angle_rad, 0.1, 0.04, 0.5,
            contains=["R", "0.04"])
    _raises(hy.screening_first_maximum_angle_rad, 0.1, 0.45, 1.7,
            contains=["beta0_rad", "1.7"])
    _raises(hy.screening_outer_wall_depth_profile, -0.2, 2.0, 0.5,
            contains=["theta_rad", "-0.2"])
    _raises(hy.screening_outer_wall_depth_profile, 0.2, -2.0, 0.5,
            contains=["V0", "-2"])


def test_measured_froude_number_is_fr0_and_nan_where_nothing_was_measured():
    """The NaN-tolerant Fr0 of a run's measured means: the same number as froude_number on
    valid input (scalar and array), NaN where the depth or the discharge is missing or the depth
    is not positive, and no error for a depth above D (a measurement, not an input)."""
    from sphflow.hydraulics import froude_number, measured_froude_number
    assert measured_froude_number(0.0224, 0.09, 0.15) == pytest.approx(froude_number(0.0224, 0.09, 0.15), rel=1e-15)
    Q = np.array([0.0224, np.nan, 0.0224, 0.0224, 0.01])
    h = np.array([0.09, 0.09, np.nan, 0.0, 0.16])
    out = measured_froude_number(Q, h, 0.15)
    assert out[0] == pytest.approx(froude_number(0.0224, 0.09, 0.15), rel=1e-15)
    assert np.isnan(out[1:4]).all()
    assert out[4] == pytest.approx(0.01 / np.sqrt(9.81 * 0.15 * 0.16**4), rel=1e-15)
