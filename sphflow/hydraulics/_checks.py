"""Argument checks shared by the hydraulics modules.

Each raises ``ValueError`` naming the parameter, its (first offending) value and the allowed
range; NaN fails every check. Arrays are checked elementwise.
"""

from __future__ import annotations

import math

import numpy as np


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
