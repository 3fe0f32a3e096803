"""Circular-segment geometry of a part-full pipe: flow depth h in a pipe of diameter D.

Wetted central angle, flow area, top width, wetted perimeter, hydraulic radius and hydraulic
depth (Chow 1959, Table 2-1), for ``0 < h <= D``. Floats or numpy arrays (broadcast); a float
for scalar input.
"""

from __future__ import annotations

import numpy as np

from ._checks import _check_depth, _out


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
