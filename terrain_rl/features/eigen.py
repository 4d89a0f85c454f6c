"""Batched eigen-analysis of symmetric 3 × 3 matrices and the features built on it.

``numpy.linalg.eigvalsh`` costs a LAPACK call per matrix and a 100 × 100 grid needs 10,000 of them. The solver
here (``_eigen_kernel.eigh3_kernel``) is closed-form and accurate where the plain trigonometric formula is not (two
nearly equal eigenvalues, e.g. a wire's λ1 ≈ λ2 ≈ 0): it takes only the *isolated* eigenvalue from the
trigonometric solution, refines it with the Rayleigh quotient of its eigenvector, and gets the other two from
the 2 × 2 matrix deflated onto the orthogonal plane, whose eigenvalues have a cancellation-free formula.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ._eigen_kernel import eigh3_kernel


def eigh3(matrices):
    """Eigenvalues (descending, λ0 ≥ λ1 ≥ λ2) and the unit eigenvector of λ2 of symmetric 3 × 3 matrices.

    ``matrices`` has shape (..., 3, 3); only the upper triangle is read. A matrix with any NaN/inf gives NaN.
    The eigenvector (the surface normal of a covariance) is signed to point up (+z). Agrees with
    ``numpy.linalg.eigvalsh`` to about 1e-15 × λmax.
    """
    m = np.asarray(matrices, dtype=np.float64)
    if m.ndim < 2 or m.shape[-2:] != (3, 3):
        raise InputError(f"eigh3 needs an array of 3 × 3 matrices, shape (..., 3, 3); got {m.shape}")
    batch = m.shape[:-2]
    flat = m.reshape(-1, 3, 3)
    count = flat.shape[0]
    eig = np.empty((count, 3))
    normal = np.empty((count, 3))
    eigh3_kernel(
        np.ascontiguousarray(flat[:, 0, 0]), np.ascontiguousarray(flat[:, 0, 1]),
        np.ascontiguousarray(flat[:, 0, 2]), np.ascontiguousarray(flat[:, 1, 1]),
        np.ascontiguousarray(flat[:, 1, 2]), np.ascontiguousarray(flat[:, 2, 2]), eig, normal,
    )
    return eig.reshape(*batch, 3), normal.reshape(*batch, 3)


def eigvalsh3(matrices) -> np.ndarray:
    """Eigenvalues of symmetric 3 × 3 matrices, descending (λ0 ≥ λ1 ≥ λ2)."""
    return eigh3(matrices)[0]


def saliencies(eigenvalues, normalize: bool = False) -> dict[str, np.ndarray]:
    """Vandapel et al.'s saliencies from descending eigenvalues: scatter λ2, linear λ0−λ1, surface λ1−λ2.

    With ``normalize`` each is divided by λ0, which makes them scale-free (linear + surface + scatter/λ0 = 1).
    """
    lam = np.asarray(eigenvalues, dtype=float)
    out = {
        "scatter": lam[..., 2],
        "linear": lam[..., 0] - lam[..., 1],
        "surface": lam[..., 1] - lam[..., 2],
    }
    if normalize:
        with np.errstate(invalid="ignore", divide="ignore"):
            denom = np.where(lam[..., 0] > 0, lam[..., 0], np.nan)
            out = {k: v / denom for k, v in out.items()}
    return out


def slope_from_normal(normal) -> np.ndarray:
    """Angle in radians between a unit normal and the vertical."""
    n = np.asarray(normal, dtype=float)
    return np.arctan2(np.hypot(n[..., 0], n[..., 1]), np.abs(n[..., 2]))
