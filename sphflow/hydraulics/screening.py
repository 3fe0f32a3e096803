"""An APPROXIMATE, analytic screening estimate of helical-flow onset in a pipe bend.

Does the supercritical shock wave at the outer wall climb to the pipe crown (the precursor of
helical flow)? Knapp-Ippen standing-wave theory for rectangular channels (Chow 1959, ch. 17;
Knapp 1951; Ippen 1951) transplanted onto the circular section, with its top width b as the
channel width and its hydraulic depth A/b as the flow depth. A quick screen for choosing
simulation cases, not a prediction; the SPH simulation is the model.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ._checks import _check_bend, _check_depth, _check_nonnegative, _check_positive, _check_ratio, _first_bad, _fmt, _out
from .section import _area, _hyd_depth, _width
from .uniform_flow import GRAVITY, _threshold_fr0

# Default upper end of the Fr0 bracket searched by screening_onset_froude;
# well above the Fr0 <= ~6 range of pipe-bend experiments.
_FR0_MAX_DEFAULT = 20.0

_SCREENING_CAVEAT = """
    APPROXIMATION (screening only): Knapp-Ippen standing-wave theory for
    rectangular channels (Chow 1959, ch. 17; Knapp 1951; Ippen 1951) applied
    to the circular section with the channel width replaced by the top width
    b and the depth by the hydraulic depth D_h = A / b.  Assumes a single
    sharp-crested shock, small-angle wave theory, no friction and vertical
    walls; ignores the closing pipe crown, secondary currents and air."""


def screening_shock_angle_rad(F):
    """Shock (wave-front) angle beta0 = arcsin(1 / F) [rad].

    ``F`` is the classical Froude number V0 / sqrt(g D_h).  Only defined for
    supercritical flow: ``F > 1`` is required (beta0 -> pi/2 as F -> 1+).
    """
    F = np.asarray(F, dtype=float)
    bad = _first_bad(np.isfinite(F) & (F > 1), F)
    if bad is not None:
        raise ValueError(f"F = {_fmt(bad[0])} is out of range: the shock "
                         f"angle beta0 = arcsin(1/F) is only for supercritical"
                         f" flow, need 1 < F < inf")
    return _out(np.arcsin(1.0 / F))


screening_shock_angle_rad.__doc__ += _SCREENING_CAVEAT


def screening_first_maximum_angle_rad(b, R, beta0_rad):
    """Bend angle theta0 [rad] of the first outer-wall depth maximum.

    ``theta0 = arctan( b / ((R + b/2) * tan(beta0)) )``  (Knapp 1951;
    Chow 1959 ch. 17), with ``b`` the channel (here: top) width [m], ``R``
    the centreline bend radius [m] (``R > b/2``) and ``beta0_rad`` the shock
    angle in ``(0, pi/2]``.  ``theta0 = 0`` at ``beta0 = pi/2``.
    """
    b = _check_nonnegative("b", b, "m")
    R = np.asarray(R, dtype=float)
    bad = _first_bad(np.isfinite(R) & (R > 0.5 * b), R, b)
    if bad is not None:
        raise ValueError(f"R = {_fmt(bad[0])} m is out of range: need "
                         f"b/2 = {_fmt(0.5 * bad[1])} m < R < inf")
    beta0 = np.asarray(beta0_rad, dtype=float)
    bad = _first_bad((beta0 > 0) & (beta0 <= 0.5 * math.pi), beta0)
    if bad is not None:
        raise ValueError(f"beta0_rad = {_fmt(bad[0])} rad is out of range: "
                         f"need 0 < beta0_rad <= pi/2")
    # arctan2 keeps beta0 = pi/2 exact (tan -> 1.6e16 would still be fine)
    return _out(np.arctan2(b * np.cos(beta0), (R + 0.5 * b) * np.sin(beta0)))


screening_first_maximum_angle_rad.__doc__ += _SCREENING_CAVEAT


def screening_outer_wall_depth_profile(theta_rad, V0, beta0_rad, g=GRAVITY):
    """Outer-wall flow depth [m] at bend angle theta (Knapp-Ippen).

    ``h_outer(theta) = (V0^2 / g) * sin^2(beta0 + theta / 2)``, valid for
    ``0 <= theta <= theta0`` (first maximum, see
    ``screening_first_maximum_angle_rad``); the caller keeps theta in that
    range.  At theta = 0 it returns ``V0^2 / (g F^2) = D_h``, i.e. the theory
    starts from the hydraulic depth, not from h0.
    """
    theta = np.asarray(theta_rad, dtype=float)
    bad = _first_bad((theta >= 0) & (theta <= math.pi), theta)
    if bad is not None:
        raise ValueError(f"theta_rad = {_fmt(bad[0])} rad is out of range: "
                         f"need 0 <= theta_rad <= pi")
    V0 = _check_nonnegative("V0", V0, "m/s")
    beta0 = np.asarray(beta0_rad, dtype=float)
    bad = _first_bad((beta0 > 0) & (beta0 <= 0.5 * math.pi), beta0)
    if bad is not None:
        raise ValueError(f"beta0_rad = {_fmt(bad[0])} rad is out of range: "
                         f"need 0 < beta0_rad <= pi/2")
    g = _check_positive("g", g, "m/s^2")
    return _out(V0 ** 2 / g * np.sin(beta0 + 0.5 * theta) ** 2)


screening_outer_wall_depth_profile.__doc__ += _SCREENING_CAVEAT


class OuterWallMaximum(NamedTuple):
    """Screening maximum of the outer-wall depth: ``depth`` [m] and the bend
    angle ``theta_rad`` [rad] where it occurs."""

    depth: float
    theta_rad: float


def _screening_max_unchecked(eta, Fr0, R_over_D, Theta_rad):
    """Dimensionless core: returns (h_max / D, theta_max_rad, F).

    Works in units of D (g and D cancel: h_max / D depends only on
    eta = h0/D, Fr0, R/D and Theta).  No validation; 1/F is clipped to 1 so
    that bisection points a rounding error above the F = 1 threshold stay
    finite."""
    a = _area(eta, 1.0)
    b = _width(eta, 1.0)
    d = _hyd_depth(eta, 1.0)
    # V0^2 / (g D) and F^2 in terms of Fr0: Q = Fr0 sqrt(g D^5) eta^2
    v2 = (Fr0 * eta ** 2 / a) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        F = np.sqrt(v2 / d)
        beta0 = np.arcsin(np.minimum(1.0 / F, 1.0))
    theta0 = np.arctan2(b * np.cos(beta0), (R_over_D + 0.5 * b) * np.sin(beta0))
    # sin^2(beta0 + theta/2) rises until theta = pi - 2 beta0; theta0 is
    # always below that (b/(R+b/2) < 2), the min is only a safeguard.
    theta_max = np.minimum(np.minimum(theta0, Theta_rad), math.pi - 2.0 * beta0)
    h_max = v2 * np.sin(beta0 + 0.5 * theta_max) ** 2
    return h_max, theta_max, F


def _screening_validated(D, h0, Fr0, R, Theta_rad, g):
    h0, D = _check_depth("h0", h0, D)
    Fr0 = _check_positive("Fr0", Fr0, "")
    g = _check_positive("g", g, "m/s^2")
    R, Theta_rad = _check_bend(R, Theta_rad, D)
    eta = h0 / D
    h_max, theta_max, F = _screening_max_unchecked(eta, Fr0, R / D, Theta_rad)
    bad = _first_bad(F > 1, Fr0, F, eta)
    if bad is not None:
        fr0_c = float(_threshold_fr0(bad[2])) if bad[2] < 1 else math.inf
        raise ValueError(
            f"Fr0 = {_fmt(bad[0])} is out of range for the screening "
            f"estimate: it gives classical Froude number F = V0/sqrt(g*A/b) "
            f"= {_fmt(bad[1])} <= 1, but the Knapp-Ippen screening is only "
            f"for supercritical flow; need Fr0 > {_fmt(fr0_c)} at "
            f"h0/D = {_fmt(bad[2])}")
    return h_max * D, theta_max


def screening_outer_wall_depth(D, h0, Fr0, R, Theta_rad, g=GRAVITY):
    """Screening estimate of the maximum outer-wall depth in a pipe bend.

    With ``b = top_width(h0, D)``, ``D_h = A / b``, ``V0 = Q / A``,
    ``Q = Fr0 sqrt(g D h0^4)``:

    * ``F = V0 / sqrt(g D_h)``, must be > 1 (else ValueError);
    * ``beta0 = arcsin(1 / F)``;
    * ``theta0 = arctan(b / ((R + b/2) tan beta0))``;
    * ``h_outer(theta) = (V0^2 / g) sin^2(beta0 + theta / 2)`` for
      ``0 <= theta <= min(theta0, Theta)``;

    returns ``OuterWallMaximum(depth, theta_rad)``, the maximum of
    ``h_outer`` over that range and where it occurs.  Because
    ``theta0 < pi - 2 beta0`` always holds, ``h_outer`` is increasing on the
    range and the maximum sits at ``theta = min(theta0, Theta)``.

    Parameters: ``D`` pipe diameter [m]; ``h0`` approach depth [m]
    (``0 < h0 <= D``); ``Fr0`` pipe Froude number (> 0); ``R`` centreline
    bend radius [m] (``R > D/2``); ``Theta_rad`` bend deflection angle
    (``0 < Theta_rad <= pi``); ``g`` [m/s^2].  Arrays broadcast.

    Sources: Knapp (1951); Chow (1959) ch. 17.
    """
    h_max, theta_max = _screening_validated(D, h0, Fr0, R, Theta_rad, g)
    return OuterWallMaximum(_out(h_max), _out(theta_max))


screening_outer_wall_depth.__doc__ += _SCREENING_CAVEAT


def screening_predicts_helical(D, h0, Fr0, R, Theta_rad, g=GRAVITY):
    """Whether the screening estimate predicts crown contact (helical flow).

    True where ``screening_outer_wall_depth(...).depth >= D``, i.e. the
    Knapp-Ippen outer-wall wave reaches the pipe crown.  Same parameters and
    ValueErrors as ``screening_outer_wall_depth`` (subcritical inflow
    raises).  Returns a bool (or bool array for array input).

    Sources: Knapp (1951); Chow (1959) ch. 17.
    """
    h_max, _ = _screening_validated(D, h0, Fr0, R, Theta_rad, g)
    D = np.asarray(D, dtype=float)
    res = h_max >= D
    return bool(res) if np.ndim(res) == 0 else res


screening_predicts_helical.__doc__ += _SCREENING_CAVEAT


def screening_onset_froude(D, h0_over_D, R, Theta_rad, g=GRAVITY,
                           fr0_max=_FR0_MAX_DEFAULT, rtol=1e-13):
    """Screening estimate of the pipe Froude number at helical-flow onset.

    Solves ``screening_outer_wall_depth(D, h0, Fr0, R, Theta).depth = D``
    for Fr0 by bisection, with ``h0 = h0_over_D * D``, over the bracket
    ``(Fr0_c, fr0_max]`` where ``Fr0_c = supercritical_threshold_fr0(h0/D)``
    (classical F = 1) and ``fr0_max`` defaults to 20.

    What the bisection assumes, and why it holds: at fixed geometry the
    screening maximum is ``D_h (cos(t/2) + sqrt(F^2 - 1) sin(t/2))^2`` with
    ``t = min(theta0, Theta)``; it increases with F at fixed t, increases
    with t while ``t < pi - 2 beta0`` (always true here), and t grows with
    F, so the maximum is strictly increasing in Fr0, from ``D_h`` at
    ``F -> 1+`` to infinity.  (Checked numerically in the tests.)  Hence at
    most one crossing, and:

    * returns ``nan`` when ``D_h >= D`` (``h0/D`` above about 0.85098): the
      screen already predicts crown contact for every supercritical Fr0;
    * returns ``nan`` when the predicted maximum at ``fr0_max`` is still
      below D, or when ``fr0_max <= Fr0_c`` (empty bracket).

    The result is independent of D and g for fixed ``R/D`` and Theta (they
    cancel in the dimensionless form); both are still validated.

    Parameters: ``D`` [m]; ``h0_over_D`` in (0, 1); ``R`` [m] > D/2;
    ``Theta_rad`` in (0, pi]; ``g`` [m/s^2]; ``fr0_max`` (> 0) upper end of
    the search; ``rtol`` relative tolerance on Fr0.  Scalars only.

    Sources: Knapp (1951); Chow (1959) ch. 17.
    """
    for name, v in (("D", D), ("h0_over_D", h0_over_D), ("R", R),
                    ("Theta_rad", Theta_rad), ("g", g), ("fr0_max", fr0_max)):
        if np.ndim(v) != 0:
            raise ValueError(f"{name} must be a scalar for "
                             f"screening_onset_froude, got shape {np.shape(v)}")
    D = float(_check_positive("D", D, "m"))
    eta = float(_check_ratio("h0_over_D", h0_over_D))
    _check_positive("g", g, "m/s^2")
    R, Theta_rad = (float(x) for x in _check_bend(R, Theta_rad, D))
    fr0_max = float(_check_positive("fr0_max", fr0_max, ""))
    rtol = float(_check_positive("rtol", rtol, ""))

    if _hyd_depth(eta, 1.0) >= 1.0:
        return math.nan
    lo = float(_threshold_fr0(eta))
    hi = fr0_max
    if hi <= lo:
        return math.nan

    def excess(fr0):
        return float(_screening_max_unchecked(eta, fr0, R / D, Theta_rad)[0]) - 1.0

    # excess(lo) = D_h/D - 1 < 0 analytically; evaluating it at F = 1 exactly
    # would be fragile, so it is not evaluated.
    if excess(hi) < 0.0:
        return math.nan
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if excess(mid) < 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= rtol * hi:
            break
    return 0.5 * (lo + hi)


screening_onset_froude.__doc__ += _SCREENING_CAVEAT
