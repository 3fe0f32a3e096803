"""Tait equation of state, the paper's Eq. 5: P = B ((rho/rho0)^gamma - 1), B = c0^2 rho0 / gamma.

The pair loops need P/rho^2 and the local speed of sound c = sqrt(dP/drho) =
c0 (rho/rho0)^((gamma-1)/2), so both are evaluated once per particle per force evaluation.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, inline="always")
def tait_pressure(rho, rho0, tait_b, gamma):
    """P(rho) of the paper's Eq. 5 [Pa]."""
    return tait_b * ((rho / rho0) ** gamma - 1.0)


@njit(cache=True, inline="always")
def tait_sound_speed(rho, rho0, c0, gamma):
    """c(rho) = sqrt(dP/drho) = c0 (rho/rho0)^((gamma-1)/2) [m/s]."""
    return c0 * (rho / rho0) ** (0.5 * (gamma - 1.0))


@njit(cache=True, inline="always")
def tait_terms_gamma7(rho_i, rho0, tait_b, c0):
    """(P/rho^2, c) at density rho_i for gamma = 7, the reference paper's: integer powers by multiplication,
    several times faster than pow."""
    ratio = rho_i / rho0
    ratio3 = ratio * ratio * ratio
    return tait_b * (ratio3 * ratio3 * ratio - 1.0) / (rho_i * rho_i), c0 * ratio3


@njit(cache=True, inline="always")
def tait_terms(rho_i, rho0, tait_b, gamma, c0):
    """(P/rho^2, c) at density rho_i for any gamma."""
    return tait_pressure(rho_i, rho0, tait_b, gamma) / (rho_i * rho_i), tait_sound_speed(rho_i, rho0, c0, gamma)


@njit(parallel=True, cache=True)
def pressure_terms(n, rho, rho0, tait_b, gamma, c0, p_over_rho2, sound):
    """Fill P_i/rho_i^2 and c_i for the first n particles."""
    if gamma == 7.0:
        for i in prange(n):
            p_over_rho2[i], sound[i] = tait_terms_gamma7(rho[i], rho0, tait_b, c0)
        return
    for i in prange(n):
        p_over_rho2[i], sound[i] = tait_terms(rho[i], rho0, tait_b, gamma, c0)


def hydrostatic_density(depth, rho0: float, tait_b: float, gamma: float, gravity: float):
    """Density whose Tait pressure equals rho0 g depth (depth below the free surface, >= 0)."""
    depth = np.maximum(np.asarray(depth, dtype=np.float64), 0.0)
    return rho0 * (1.0 + rho0 * gravity * depth / tait_b) ** (1.0 / gamma)
