"""Cubic-spline kernel (seed Eq. 4): normalisation, zero-mean gradient, derivative consistency.

On a lattice of spacing dx = h/20 the midpoint sums approximate the integrals with an error
of order (dx/h)^2 ~ 2.5e-3 times the kernel's curvature scale, well inside 1e-3 for the
smooth cubic spline (its second derivative is bounded by ~3 sigma/h^2); the tolerance 1e-3 is
the one the solver issue asks for.
"""

import math

import numpy as np
import pytest

from sphflow.sph.kernels import grad_factor, kernel_sigma, kernel_value

H = 0.01


def lattice_offsets(dims, dx, shift):
    axis = np.arange(-2.0 * H - dx, 2.0 * H + 2 * dx, dx)
    grids = np.meshgrid(*([axis] * dims), indexing="ij")
    pts = np.stack([g.ravel() for g in grids], axis=1) + shift[:dims]
    return pts


@pytest.mark.parametrize("dims", [2, 3])
def test_kernel_integrates_to_one_and_gradient_to_zero(dims):
    dx = H / 20
    sigma = kernel_sigma(H, dims)
    # An off-lattice evaluation point, so that symmetry alone cannot zero the gradient sum.
    pts = lattice_offsets(dims, dx, np.array([0.31, 0.17, 0.43]) * dx)
    r = np.linalg.norm(pts, axis=1)
    w = np.array([kernel_value(ri, 1.0 / H, sigma) for ri in r])
    f = np.array([grad_factor(ri, 1.0 / H, sigma) if ri > 0 else 0.0 for ri in r])
    volume = dx**dims
    assert abs(np.sum(w) * volume - 1.0) < 1e-3
    grad = (f[:, None] * pts).sum(axis=0) * volume  # grad W(r) = (dW/dr / r) r
    assert np.all(np.abs(grad) * H < 1e-3)  # made dimensionless with h


@pytest.mark.parametrize("dims", [2, 3])
def test_gradient_is_derivative_of_value(dims):
    sigma = kernel_sigma(H, dims)
    for q in (0.1, 0.5, 0.99, 1.01, 1.5, 1.9):
        r = q * H
        eps = 1e-7 * H
        numeric = (kernel_value(r + eps, 1 / H, sigma) - kernel_value(r - eps, 1 / H, sigma)) / (2 * eps)
        assert math.isclose(grad_factor(r, 1 / H, sigma) * r, numeric, rel_tol=1e-6)


def test_kernel_is_continuous_and_compact():
    sigma = kernel_sigma(H, 3)
    for q in (1.0, 2.0):
        below = kernel_value((q - 1e-9) * H, 1 / H, sigma)
        above = kernel_value((q + 1e-9) * H, 1 / H, sigma)
        assert abs(below - above) < 1e-6 * sigma
    assert kernel_value(2.0 * H, 1 / H, sigma) == 0.0
    assert grad_factor(2.5 * H, 1 / H, sigma) == 0.0
    assert kernel_sigma(H, 3) == pytest.approx(1 / (math.pi * H**3))
    assert kernel_sigma(H, 2) == pytest.approx(10 / (7 * math.pi * H**2))
