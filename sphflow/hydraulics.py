"""Open-channel hydraulics of part-full circular pipes, and an analytic
screening estimate of helical-flow onset in pipe bends.

Everything is in SI units (m, s, m^3/s, m/s^2).  Angles are radians inside
the functions; argument and return names carry ``_rad`` (or ``_deg``) where
an angle crosses the API.

Contents
--------
* Circular-segment geometry for flow depth ``h`` in a pipe of diameter ``D``
  (``0 < h <= D``): wetted central angle, flow area, top width, wetted
  perimeter, hydraulic radius, hydraulic depth.
* The pipe Froude number ``Fr0 = Q / sqrt(g D h0^4)`` used by the reference
  paper, its inverse, the mean velocity and the classical Froude number
  ``V0 / sqrt(g A / b)``; ``uniform_inflow_state`` bundles them.
* ``screening_*``: an APPROXIMATE, analytic screening estimate of whether the
  supercritical shock wave at the outer wall of a bend climbs to the pipe
  crown (the precursor of helical / "rolling" flow).  It transplants the
  Knapp-Ippen standing-wave theory for RECTANGULAR channels (Chow 1959,
  ch. 17) onto the circular section by using its top width ``b`` as the
  channel width and its hydraulic depth ``Dh = A/b`` as the flow depth.  It
  assumes a single sharp-crested shock, small-angle (linear) wave theory,
  no friction and a vertical-walled channel of width ``b``.  It is a quick
  screen for choosing simulation cases, not a prediction; the SPH
  simulation is the model.

Geometry functions accept floats or numpy arrays (broadcast elementwise) and
return a float for scalar input.  Bad input raises ``ValueError`` naming the
parameter, its value and the allowed range.

References
----------
* Chow, V. T. (1959). *Open-Channel Hydraulics*, McGraw-Hill, ch. 17
  (supercritical flow in channels of nonlinear alignment: Knapp-Ippen
  theory of standing waves in bends).
* Knapp, R. T. (1951). Design of channel curves for supercritical flow.
  *Trans. ASCE* 116, 296-325.
* Ippen, A. T. (1951). Mechanics of supercritical flow. *Trans. ASCE* 116,
  268-295.
* Hager, W. H. (2010). *Wastewater Hydraulics*, 2nd ed., Springer
  (circular-pipe Froude number ``Q / sqrt(g D h^4)``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

__all__ = [
    "GRAVITY",
    "wetted_angle_rad",
    "flow_area",
    "top_width",
    "wetted_perimeter",
    "hydraulic_radius",
    "hydraulic_depth",
    "froude_number",
    "discharge_from_froude",
    "mean_velocity",
    "classical_froude_number",
    "supercritical_threshold_fr0",
    "InflowState",
    "uniform_inflow_state",
    "screening_shock_angle_rad",
    "screening_first_maximum_angle_rad",
    "screening_outer_wall_depth_profile",
    "OuterWallMaximum",
    "screening_outer_wall_depth",
    "screening_predicts_helical",
    "screening_onset_froude",
]

GRAVITY = 9.81
"""Default gravitational acceleration g [m/s^2] (the value used by the
reference paper)."""

# Default upper end of the Fr0 bracket searched by screening_onset_froude;
# well above the Fr0 <= ~6 range of pipe-bend experiments.
_FR0_MAX_DEFAULT = 20.0


# --------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------

def _fmt(x: float) -> str:
    return f"{float(x):.10g}"


def _u(unit: str) -> str:
    return f" {unit}" if unit else ""


def _first_bad(ok, *values):
    """Scalars of ``values`` at the first position where ``ok`` is False,
    or None when ``ok`` holds everywhere (NaN compares False, so NaN input
    lands here too)."""
    arrays = np.broadcast_arrays(np.asarray(ok, dtype=bool),
                                 *(np.asarray(v, dtype=float) for v in values))
    ok_b = arrays[0]
    if ok_b.all():
        return None
    i = int(np.flatnonzero(~ok_b.ravel())[0])
    return tuple(float(a.ravel()[i]) for a in arrays[1:])


def _check_positive(name: str, x, unit: str):
    x = np.asarray(x, dtype=float)
    bad = _first_bad(np.isfinite(x) & (x > 0), x)
    if bad is not None:
        raise ValueError(f"{name} = {_fmt(bad[0])}{_u(unit)} is out of range:"
                         f" need 0 < {name} < inf")
    return x


def _check_nonnegative(name: str, x, unit: str):
    x = np.asarray(x, dtype=float)
    bad = _first_bad(np.isfinite(x) & (x >= 0), x)
    if bad is not None:
        raise ValueError(f"{name} = {_fmt(bad[0])}{_u(unit)} is out of range:"
                         f" need 0 <= {name} < inf")
    return x


def _check_depth(name: str, h, D):
    D = _check_positive("D", D, "m")
    h = np.asarray(h, dtype=float)
    bad = _first_bad((h > 0) & (h <= D), h, D)
    if bad is not None:
        raise ValueError(f"{name} = {_fmt(bad[0])} m is out of range: "
                         f"need 0 < {name} <= D = {_fmt(bad[1])} m")
    return h, D


def _check_ratio(name: str, eta):
    eta = np.asarray(eta, dtype=float)
    bad = _first_bad((eta > 0) & (eta < 1), eta)
    if bad is not None:
        raise ValueError(f"{name} = {_fmt(bad[0])} is out of range: "
                         f"need 0 < {name} < 1")
    return eta


def _check_bend(R, Theta_rad, D):
    R = np.asarray(R, dtype=float)
    bad = _first_bad(np.isfinite(R) & (R > 0.5 * D), R, D)
    if bad is not None:
        raise ValueError(f"R = {_fmt(bad[0])} m is out of range: need "
                         f"D/2 = {_fmt(0.5 * bad[1])} m < R < inf (the bend "
                         f"centreline radius must exceed the pipe radius)")
    Theta_rad = np.asarray(Theta_rad, dtype=float)
    bad = _first_bad((Theta_rad > 0) & (Theta_rad <= math.pi), Theta_rad)
    if bad is not None:
        raise ValueError(f"Theta_rad = {_fmt(bad[0])} rad "
                         f"({_fmt(math.degrees(bad[0]))} deg) is out of "
                         f"range: need 0 < Theta_rad <= pi")
    return R, Theta_rad


def _out(x):
    """float for 0-d results so scalar callers get plain Python floats."""
    x = np.asarray(x)
    return float(x) if x.ndim == 0 else x


# --------------------------------------------------------------------------
# circular-segment geometry
# --------------------------------------------------------------------------

def _angle(h, D):
    # clip only guards the last ulp; h <= D is already enforced
    return 2.0 * np.arccos(np.clip(1.0 - 2.0 * h / D, -1.0, 1.0))


def _area(h, D):
    phi = _angle(h, D)
    return D * D / 8.0 * (phi - np.sin(phi))


def _width(h, D):
    # the sqrt form is exactly 0 at h = D and exactly D at h = D/2,
    # where D*sin(phi/2) would leave rounding residue
    return 2.0 * np.sqrt(h * np.maximum(D - h, 0.0))


def _hyd_depth(h, D):
    A = _area(h, D)
    b = _width(h, D)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(b > 0, A / np.where(b > 0, b, 1.0), np.inf)


def wetted_angle_rad(h, D):
    """Wetted central angle of a circular segment [rad].

    ``phi = 2 * arccos(1 - 2 h / D)``, the angle subtended at the pipe centre
    by the free-surface chord, measured across the wetted part (``phi -> 0``
    as ``h -> 0``, ``phi = pi`` half full, ``phi = 2 pi`` full).

    Source: circular-segment geometry, e.g. Chow (1959) Table 2-1 /
    Hager (2010) ch. on circular channels.

    Parameters: ``h`` flow depth [m], ``0 < h <= D``; ``D`` pipe diameter [m].
    """
    h, D = _check_depth("h", h, D)
    return _out(_angle(h, D))


def flow_area(h, D):
    """Flow (wetted cross-section) area [m^2] of a circular pipe at depth h.

    ``A = D^2 / 8 * (phi - sin(phi))`` with ``phi = wetted_angle_rad(h, D)``.
    ``A = pi D^2 / 8`` half full and ``pi D^2 / 4`` full.

    Source: circular-segment area, Chow (1959) Table 2-1.
    """
    h, D = _check_depth("h", h, D)
    return _out(_area(h, D))


def top_width(h, D):
    """Free-surface (top) width b [m] of a circular pipe at depth h.

    ``b = D sin(phi / 2) = 2 sqrt(h (D - h))``; ``b = D`` half full and
    ``b = 0`` at ``h = D``.  It is ``dA/dh``.

    Source: chord of a circle, Chow (1959) Table 2-1.
    """
    h, D = _check_depth("h", h, D)
    return _out(_width(h, D))


def wetted_perimeter(h, D):
    """Wetted perimeter P [m] of a circular pipe at depth h.

    ``P = D phi / 2`` with ``phi = wetted_angle_rad(h, D)``; ``pi D / 2``
    half full, ``pi D`` full.

    Source: arc length of a circle, Chow (1959) Table 2-1.
    """
    h, D = _check_depth("h", h, D)
    return _out(0.5 * D * _angle(h, D))


def hydraulic_radius(h, D):
    """Hydraulic radius R_h = A / P [m] of a circular pipe at depth h.

    ``R_h = D / 4 * (1 - sin(phi) / phi)``; ``D / 4`` both half full and full.

    Source: Chow (1959) Table 2-1.
    """
    h, D = _check_depth("h", h, D)
    phi = _angle(h, D)
    return _out(D / 4.0 * (1.0 - np.sin(phi) / phi))


def hydraulic_depth(h, D):
    """Hydraulic depth D_h = A / b [m] of a circular pipe at depth h.

    ``D_h = D / 8 * (phi - sin(phi)) / sin(phi / 2)``.  At ``h = D`` the top
    width is zero and this function RETURNS ``inf`` (no exception), so the
    classical Froude number ``V / sqrt(g D_h)`` tends to 0 there.
    ``D_h`` exceeds ``D`` for ``h / D`` above about 0.85098.

    Source: Chow (1959) sec. 2-5 and Table 2-1.
    """
    h, D = _check_depth("h", h, D)
    return _out(_hyd_depth(h, D))


# --------------------------------------------------------------------------
# discharge, velocity, Froude numbers
# --------------------------------------------------------------------------

def froude_number(Q, h0, D, g=GRAVITY):
    """Pipe Froude number of the reference paper (dimensionless).

    ``Fr0 = Q / sqrt(g * D * h0^4)``.

    This is the circular-pipe Froude number of Hager (2010), a closed-form
    stand-in for the classical ``V / sqrt(g A / b)``; the two agree to a few
    per cent only for moderate ``h0 / D`` (compare ``classical_froude_number``).

    Parameters: ``Q`` discharge [m^3/s] (>= 0), ``h0`` approach flow depth
    [m] (``0 < h0 <= D``), ``D`` pipe diameter [m], ``g`` [m/s^2].
    """
    Q = _check_nonnegative("Q", Q, "m^3/s")
    h0, D = _check_depth("h0", h0, D)
    g = _check_positive("g", g, "m/s^2")
    return _out(Q / np.sqrt(g * D * h0 ** 4))


def discharge_from_froude(Fr0, h0, D, g=GRAVITY):
    """Discharge Q [m^3/s] for a given pipe Froude number (inverse of
    ``froude_number``).

    ``Q = Fr0 * sqrt(g * D * h0^4)``.

    Source: definition of the reference paper's Fr0 (Hager 2010).
    """
    Fr0 = _check_nonnegative("Fr0", Fr0, "")
    h0, D = _check_depth("h0", h0, D)
    g = _check_positive("g", g, "m/s^2")
    return _out(Fr0 * np.sqrt(g * D * h0 ** 4))


def mean_velocity(Q, h0, D):
    """Cross-section mean velocity V0 = Q / A(h0) [m/s].

    Source: continuity, ``A`` from ``flow_area``.
    """
    Q = _check_nonnegative("Q", Q, "m^3/s")
    h0, D = _check_depth("h0", h0, D)
    return _out(Q / _area(h0, D))


def classical_froude_number(Q, h0, D, g=GRAVITY):
    """Classical Froude number based on hydraulic depth (dimensionless).

    ``F = V0 / sqrt(g * D_h)`` with ``V0 = Q / A(h0)`` and ``D_h = A / b``;
    flow is supercritical for ``F > 1``.  Returns 0 at ``h0 = D``
    (``D_h = inf``).

    Source: Chow (1959) sec. 3-3, eq. (3-4).
    """
    Q = _check_nonnegative("Q", Q, "m^3/s")
    h0, D = _check_depth("h0", h0, D)
    g = _check_positive("g", g, "m/s^2")
    return _out(Q / _area(h0, D) / np.sqrt(g * _hyd_depth(h0, D)))


def _threshold_fr0(eta):
    # Fr0 where F = 1: Q = A sqrt(g Dh)  =>  Fr0 = A sqrt(Dh / D) / h0^2;
    # with A = D^2 a(eta), Dh = D d(eta) the D and g drop out.
    a = _area(eta, 1.0)
    d = _hyd_depth(eta, 1.0)
    return a * np.sqrt(d) / eta ** 2


def supercritical_threshold_fr0(h0_over_D):
    """Pipe Froude number Fr0 at which the classical Froude number is 1.

    Setting ``V0 / sqrt(g A / b) = 1`` gives ``Q = A sqrt(g A / b)``, so
    ``Fr0_c = A sqrt(D_h / D) / h0^2 = a(eta) sqrt(d(eta)) / eta^2`` with
    ``eta = h0 / D``, ``a = A / D^2``, ``d = D_h / D``.  Independent of ``D``
    and ``g``.  Fr0 > Fr0_c is supercritical in the classical sense.
    Values: 1.0886 as ``eta -> 0``, 0.984 at ``eta = 0.5``, a minimum of
    about 0.959 near ``eta = 0.72``, 1.59 at ``eta = 0.99``, and unbounded
    as ``eta -> 1`` (``b -> 0``).

    Source: Chow (1959) sec. 3-3 with the Fr0 definition of Hager (2010).

    Parameters: ``h0_over_D`` filling ratio, ``0 < h0_over_D < 1``.
    """
    eta = _check_ratio("h0_over_D", h0_over_D)
    return _out(_threshold_fr0(eta))


@dataclass(frozen=True)
class InflowState:
    """Uniform approach-flow state in a circular pipe (all SI).

    Fields: ``D`` diameter [m], ``h0`` depth [m], ``Q`` discharge [m^3/s],
    ``A`` flow area [m^2], ``V0`` mean velocity [m/s], ``top_width`` b [m],
    ``hydraulic_depth`` A/b [m] (inf at h0 = D), ``Fr0`` pipe Froude number
    Q/sqrt(g D h0^4), ``F_classical`` V0/sqrt(g A/b), ``g`` [m/s^2].
    """

    D: float
    h0: float
    Q: float
    A: float
    V0: float
    top_width: float
    hydraulic_depth: float
    Fr0: float
    F_classical: float
    g: float

    @property
    def h0_over_D(self) -> float:
        """Filling ratio h0 / D."""
        return self.h0 / self.D


def uniform_inflow_state(D, h0, Fr0, g=GRAVITY) -> InflowState:
    """Approach-flow state from pipe diameter, depth and pipe Froude number.

    ``Q = Fr0 sqrt(g D h0^4)`` (reference paper / Hager 2010),
    ``A = D^2 (phi - sin phi) / 8``, ``V0 = Q / A``, ``b = 2 sqrt(h0 (D-h0))``,
    ``D_h = A / b``, ``F = V0 / sqrt(g D_h)`` (Chow 1959 eq. 3-4).

    Scalars only (returns a frozen dataclass of floats).
    """
    for name, v in (("D", D), ("h0", h0), ("Fr0", Fr0), ("g", g)):
        if np.ndim(v) != 0:
            raise ValueError(f"{name} must be a scalar for uniform_inflow_state,"
                             f" got an array of shape {np.shape(v)}")
    Q = discharge_from_froude(Fr0, h0, D, g)
    return InflowState(
        D=float(D),
        h0=float(h0),
        Q=Q,
        A=flow_area(h0, D),
        V0=mean_velocity(Q, h0, D),
        top_width=top_width(h0, D),
        hydraulic_depth=hydraulic_depth(h0, D),
        Fr0=float(Fr0),
        F_classical=classical_froude_number(Q, h0, D, g),
        g=float(g),
    )


# --------------------------------------------------------------------------
# analytic screening estimate (Knapp-Ippen, APPROXIMATE)
# --------------------------------------------------------------------------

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
