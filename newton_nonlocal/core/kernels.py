# SPDX-License-Identifier: Apache-2.0
"""Smoothing kernels shared by every solver (thesis sec. 6.3, eq. 133).

All functions take the *support radius* ``h`` [m] (the kernel vanishes for ``r >= h``) and the
spatial dimension ``dim`` (2 or 3), which selects the normalisation so that the kernel
integrates to one in that dimension.
"""

import math

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})  # no adjoints: nothing differentiates through the package (compiles 2.6-5x faster, docs/performance.md)

__all__ = ["cubic_kernel", "cubic_kernel_derivative", "pair_weight", "pair_weight_np"]


@wp.func
def _cubic_sigma(h: float, dim: int) -> float:
    if dim == 2:
        return 40.0 / (7.0 * wp.pi * h * h)
    return 8.0 / (wp.pi * h * h * h)


@wp.func
def cubic_kernel(r: float, h: float, dim: int) -> float:
    """Cubic B-spline W(r) [1/m^dim] with compact support ``h`` (thesis eq. 133)."""
    q = r / h
    s = _cubic_sigma(h, dim)
    if q <= 0.5:
        return s * (6.0 * q * q * q - 6.0 * q * q + 1.0)
    if q < 1.0:
        t = 1.0 - q
        return s * 2.0 * t * t * t
    return 0.0


@wp.func
def cubic_kernel_derivative(r: float, h: float, dim: int) -> float:
    """dW/dr [1/m^(dim+1)] of :func:`cubic_kernel` (non-positive)."""
    q = r / h
    s = _cubic_sigma(h, dim)
    if q <= 0.5:
        return s * (18.0 * q * q - 12.0 * q) / h
    if q < 1.0:
        t = 1.0 - q
        return -s * 6.0 * t * t / h
    return 0.0


@wp.func
def pair_weight(r: float, h: float, dim: int) -> float:
    """Symmetric pair weight w(r) = -r dW/dr [1/m^dim] of the nonlocal operators (thesis eq. 82-94).

    The thesis leaves the weight function free. With ``w = -r W'`` the pair coefficients ``w / r^2`` and
    ``w n / r`` stay bounded as ``r -> 0`` (they are the usual SPH Laplacian and gradient weights), so two
    particles that come close cannot make the pressure system singular.
    """
    return -r * cubic_kernel_derivative(r, h, dim)


def quat_to_matrix_np(q) -> np.ndarray:
    """Rotation matrix ``(3, 3)`` (column-vector convention) of a unit quaternion ``(x, y, z, w)`` (Warp order)."""
    x, y, z, w = (float(c) for c in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def pair_weight_np(r: np.ndarray, h: float, dim: int) -> np.ndarray:
    """NumPy twin of :func:`pair_weight` (float64)."""
    q = np.asarray(r, dtype=np.float64) / h
    s = 40.0 / (7.0 * math.pi * h * h) if dim == 2 else 8.0 / (math.pi * h**3)
    d = np.where(q <= 0.5, (18.0 * q**2 - 12.0 * q) / h, -6.0 * np.clip(1.0 - q, 0.0, None) ** 2 / h)
    return -np.asarray(r, dtype=np.float64) * s * np.where(q < 1.0, d, 0.0)


@wp.kernel
def speed_max(v: wp.array[wp.vec3], active: wp.array[wp.int32], out: wp.array[float]):
    """``out[0] = max(out[0], |v_i|)`` over active particles [m/s] (the caller zeroes ``out``)."""
    i = wp.tid()
    if active[i] != 0:
        wp.atomic_max(out, 0, wp.length(v[i]))
