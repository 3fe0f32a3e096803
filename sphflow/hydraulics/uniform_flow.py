"""The uniform approach flow: discharge, mean velocity and the two Froude numbers.

The reference paper's pipe Froude number ``Fr0 = Q / sqrt(g D h0^4)`` (Hager 2010), its
inverse, the classical ``V0 / sqrt(g A / b)`` (Chow 1959 eq. 3-4), the Fr0 at which the
classical one is 1, and :class:`InflowState`, which bundles them for one inflow.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._checks import _check_depth, _check_nonnegative, _check_positive, _check_ratio, _out
from .section import _area, _hyd_depth, flow_area, hydraulic_depth, top_width

GRAVITY = 9.81
"""Default gravitational acceleration g [m/s^2] (the value used by the
reference paper)."""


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


def measured_froude_number(Q, h, D, g=GRAVITY):
    """:func:`froude_number` of a measured discharge and depth (floats or arrays): NaN where
    either is missing (NaN) or the depth is not positive, and no range check otherwise.

    A run's steady-window means are results, not input: a run with no steady gauge depth has
    NaN there, and that must reach its run file and the report as "not measured", not as an
    error.
    """
    Q, h = np.asarray(Q, dtype=float), np.asarray(h, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        fr = np.where(np.isfinite(Q) & np.isfinite(h) & (h > 0.0), Q / np.sqrt(g * D * h ** 4), np.nan)
    return _out(fr)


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
