"""The PCA plane through a set of points, from their sums: the refit step of the ground fit.

Split from :mod:`framework.lidar.ground` (issue 16, item 6: modules of at most 450 lines, functions
of at most 80). Both functions are numba kernels called from the supertile fit, once per refit;
their float operations are those of the loop they came from, so the planes are bit-identical.
"""

from __future__ import annotations

import math

from numba import njit
from numpy.typing import NDArray


@njit(cache=True, error_model="numpy")
def smallest_eigenvector(cov: NDArray) -> tuple[float, float, float]:
    """Unnormalised eigenvector of the smallest eigenvalue of a symmetric 3×3 matrix (the PCA normal).

    Closed form instead of LAPACK: thousands of 3×3 problems per sweep, where a LAPACK call's
    overhead dominates. Eigenvalues by the trigonometric formula; the eigenvector is the largest
    cross product of two rows of ``cov − λ·I`` (those rows span the plane orthogonal to it).
    """
    a00, a01, a02 = cov[0, 0], cov[0, 1], cov[0, 2]
    a11, a12, a22 = cov[1, 1], cov[1, 2], cov[2, 2]
    q = (a00 + a11 + a22) / 3.0
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    p2 = (a00 - q) ** 2 + (a11 - q) ** 2 + (a22 - q) ** 2 + 2.0 * p1
    if p2 <= 1e-30:
        return 0.0, 0.0, 1.0  # isotropic: any direction; keep level
    p = math.sqrt(p2 / 6.0)
    b00, b11, b22 = (a00 - q) / p, (a11 - q) / p, (a22 - q) / p
    b01, b02, b12 = a01 / p, a02 / p, a12 / p
    det = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    r = min(max(det / 2.0, -1.0), 1.0)
    phi = math.acos(r) / 3.0
    lam = q + 2.0 * p * math.cos(phi + 2.0 * math.pi / 3.0)  # smallest eigenvalue
    r0x, r0y, r0z = a00 - lam, a01, a02
    r1x, r1y, r1z = a01, a11 - lam, a12
    r2x, r2y, r2z = a02, a12, a22 - lam
    c0 = (r0y * r1z - r0z * r1y, r0z * r1x - r0x * r1z, r0x * r1y - r0y * r1x)
    c1 = (r0y * r2z - r0z * r2y, r0z * r2x - r0x * r2z, r0x * r2y - r0y * r2x)
    c2 = (r1y * r2z - r1z * r2y, r1z * r2x - r1x * r2z, r1x * r2y - r1y * r2x)
    n0 = c0[0] ** 2 + c0[1] ** 2 + c0[2] ** 2
    n1 = c1[0] ** 2 + c1[1] ** 2 + c1[2] ** 2
    n2 = c2[0] ** 2 + c2[1] ** 2 + c2[2] ** 2
    if n0 >= n1 and n0 >= n2:
        return c0
    if n1 >= n2:
        return c1
    return c2


@njit(cache=True, error_model="numpy")
def pca_plane(count: int, sx: float, sy: float, sz: float, sxx: float, sxy: float, sxz: float, syy: float,
              syz: float, szz: float, min_nz: float, cov: NDArray) -> tuple[bool, float, float, float, float]:
    """``(ok, a, b, c, d)``: the plane through ``count`` ≥ 3 points' mean, normal their smallest PCA axis.

    The sums are those of x, y, z and of their pairwise products. The normal is flipped up (c > 0);
    ``ok`` is False when it is undefined (zero) or steeper than ``c < min_nz``, which ends the
    refits. ``cov`` is scratch space ``(3, 3)``, reused across calls.
    """
    mx, my, mz = sx / count, sy / count, sz / count
    cov[0, 0] = sxx / count - mx * mx
    cov[0, 1] = cov[1, 0] = sxy / count - mx * my
    cov[0, 2] = cov[2, 0] = sxz / count - mx * mz
    cov[1, 1] = syy / count - my * my
    cov[1, 2] = cov[2, 1] = syz / count - my * mz
    cov[2, 2] = szz / count - mz * mz
    na, nb, nc = smallest_eigenvector(cov)
    norm = math.sqrt(na * na + nb * nb + nc * nc)
    if not norm > 0:
        return False, 0.0, 0.0, 0.0, 0.0
    if nc < 0:
        norm = -norm
    na, nb, nc = na / norm, nb / norm, nc / norm
    if nc < min_nz:
        return False, 0.0, 0.0, 0.0, 0.0
    return True, na, nb, nc, na * mx + nb * my + nc * mz
