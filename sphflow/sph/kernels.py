"""Cubic-spline smoothing kernel, the paper's Eq. 4 (Monaghan & Lattanzio 1985).

With q = r/h and support 2h:

    W(q, h) = sigma * (1 - 3/2 q^2 + 3/4 q^3)   0 <= q <= 1
    W(q, h) = sigma / 4 * (2 - q)^3              1 <= q <= 2
    W(q, h) = 0                                  q >= 2

sigma = 1/(pi h^3) in 3D (the paper's Eq. 4) and 10/(7 pi h^2) in 2D.

The pair loops need grad_i W_ij = (dW/dr) (r_i - r_j) / r, so :func:`grad_factor` returns
(dW/dr) / r, which multiplies the separation vector directly and avoids a division per pair.

Both are written as selects, not branches: both pieces are evaluated and one is kept. In a
developed flow about one neighbour in eight lies within h, at random, so a branch on q < 1 is
mispredicted about that often; on the lattice a flow starts from no neighbour is (q = 1, 1.41,
1.73), which flatters a branching kernel (docs/performance.md). The value kept is the same
expression as in the branching form, bit for bit; the discarded piece may be inf or nan
(outer at r = 0), which a select never propagates.
"""

from __future__ import annotations

import math

from numba import njit


def kernel_sigma(h: float, dims: int) -> float:
    """Normalisation sigma of the cubic spline for smoothing length h in 2 or 3 dimensions."""
    if dims == 3:
        return 1.0 / (math.pi * h**3)
    if dims == 2:
        return 10.0 / (7.0 * math.pi * h**2)
    raise ValueError(f"dims = {dims!r} is out of range: allowed 2 or 3")


@njit(cache=True, inline="always")
def separation(x_i, y_i, z_i, x, y, z, j):
    """The separation r_i - r_j of destination i (its coordinates given) from source j, and its
    square |r_i - r_j|^2, which the pair loops test against the support (2h)^2.

    For the CPU's pair-list loops only (pair_loop, shepard). The per-particle bodies of
    :mod:`.equations` write it out: the CUDA backend compiles them as device functions, and in
    numba's CUDA simulator, where CI tests that backend, each device-function call is a Python
    call, which made those tests 4x slower."""
    dx = x_i - x[j]
    dy = y_i - y[j]
    dz = z_i - z[j]
    return dx, dy, dz, dx * dx + dy * dy + dz * dz


@njit(cache=True, inline="always")
def kernel_value(r, inv_h, sigma):
    """W(r, h) of the paper's Eq. 4."""
    q = r * inv_h
    t = 2.0 - q
    inner = sigma * (1.0 - 1.5 * q * q + 0.75 * q * q * q)
    outer = 0.25 * sigma * t * t * t
    return inner if q < 1.0 else (outer if q < 2.0 else 0.0)


@njit(cache=True, inline="always")
def grad_factor(r, inv_h, sigma):
    """(dW/dr) / r, so that grad_i W_ij = grad_factor * (r_i - r_j). Zero outside the support.

    dW/dq = sigma (-3 q + 9/4 q^2) for q < 1 and -3/4 sigma (2 - q)^2 for 1 <= q < 2;
    dW/dr = dW/dq / h.
    """
    q = r * inv_h
    t = 2.0 - q
    # dW/dq / (h r) with r = q h: the q cancels, which saves a division
    inner = sigma * inv_h * inv_h * (-3.0 + 2.25 * q)
    outer = -0.75 * sigma * t * t * inv_h / r
    return inner if q < 1.0 else (outer if q < 2.0 else 0.0)
