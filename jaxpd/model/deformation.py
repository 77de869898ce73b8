"""Population-scale deformation from cell positions (paper Section 2.2, Eqs. 9–12), and the two
analytic curves of Eq. (16) that bracket it (A1: dying cells exert no influence; A2: the area
follows the survivors)."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from ..checks import ParameterError
from .status import Status

__all__ = [
    "DEGENERATE_RATIO",
    "NON_AFFINE_RESIDUAL",
    "Deformation",
    "fit_residual",
    "spread_ratio",
    "determinant",
    "deformation_gradient",
    "deformation_gradient_pairs",
    "population_growth",
    "anisotropy",
    "a1",
    "a2",
]


DEGENERATE_RATIO = 1e-2
"""The survivors' reference configuration is degenerate (status ``DEGENERATE_REFERENCE``) when
:func:`spread_ratio` of it is below this: their spread is then nearly a line, and F is fitted
to it exactly but means nothing. Chosen from the initial scenes (``docs/model.md``): the 91-cell
scene's ratio is never below 0.07 at any d ≤ 0.9, and three survivors of 7 cells are either a
triangle (ratio ≥ 1/3) or a line (ratio near 0)."""


NON_AFFINE_RESIDUAL = 0.5
"""The survivors' motion is not a shrinkage (status ``NON_AFFINE``) when :func:`fit_residual`
of the final state passes this: F's affine map then explains less than ``1 - 0.5² = 75%`` of
the spread of the survivors' final positions about their centroid. Chosen from the residual's
distribution over the 19-, 91- and 331-cell scenes of both packings and the 3-D balls
(``python -m benchmarks.fit_residual``, docs/accuracy.md)."""


class Deformation(NamedTuple):
    """``F`` (D×D, Eq. 11), ``J = det F`` and ``g = J^(1/D) − 1`` (Eq. 12; ``sqrt(J) − 1`` in
    2-D), the relative residual of that affine fit (:func:`fit_residual`) and a status code
    (``Status.CONVERGED`` or why ``g`` is NaN)."""

    F: jnp.ndarray
    J: jnp.ndarray
    g: jnp.ndarray
    status: jnp.ndarray
    fit_residual: jnp.ndarray


def determinant(A):
    """``det A`` of a 2×2 or 3×3 matrix, written out (no pivoting: exact zeros stay zero and
    the derivative is the polynomial's)."""
    if A.shape[-1] == 2:
        return A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    return jnp.dot(A[0], _cofactors(A)[0])


def _cofactors(A):
    """The cofactor matrix of a 3×3 ``A`` (``adj A = cofᵀ``; rows ``a_j × a_k``)."""
    return jnp.stack([jnp.cross(A[1], A[2]), jnp.cross(A[2], A[0]), jnp.cross(A[0], A[1])])


def _safe_inverse(A, det):
    """``A⁻¹ = adj A / det A`` (2×2 or 3×3), with ``det A = 0`` giving ``adj A`` (finite; the
    caller reports the singular reference)."""
    safe = jnp.where(det != 0, det, 1.0)
    if A.shape[-1] == 2:
        return jnp.array([[A[1, 1], -A[0, 1]], [-A[1, 0], A[0, 0]]]) / safe
    return _cofactors(A).T / safe


def _centred(X0, X1, mask):
    """The weights (1 where ``mask`` holds, else 0) and both configurations about the masked
    cells' centroids."""
    w = mask.astype(X0.dtype)
    p = jnp.maximum(jnp.sum(w), 1.0)
    c0 = X0 - jnp.sum(w[:, None] * X0, axis=0) / p
    c1 = X1 - jnp.sum(w[:, None] * X1, axis=0) / p
    return w, c0, c1


def fit_residual(X0, X1, mask, F):
    """How far the masked cells' motion from ``X0`` to ``X1`` is from the affine map of Eq. (11):
    with ``F`` the least-squares fit (:func:`deformation_gradient`) and ``c`` the translation
    that the centroids fix,

        fit_residual = sqrt( Σ_a |x_a − F X_a − c|² / Σ_a |x_a − x̄|² )

    over the masked cells ``a``: the RMS of what F leaves unexplained over the RMS spread of the
    final positions about their centroid. Scale-free (a change of unit, a rotation or a
    translation of either configuration leaves it), 0 exactly when the motion is affine, and at
    most 1 (the fit's residual is orthogonal to its part, so both sum to the spread). NaN where
    the final positions have no spread."""
    w, c0, c1 = _centred(X0, X1, mask)
    r = c1 - c0 @ F.T
    spread = jnp.sum(w[:, None] * c1 * c1)
    return jnp.sqrt(jnp.sum(w[:, None] * r * r) / jnp.where(spread > 0, spread, jnp.nan))


def deformation_gradient(X0, X1, mask):
    """Eq. (11) ``F = Λ Λ0ᵀ (Λ0 Λ0ᵀ)⁻¹`` over the ``p(p − 1)`` pair vectors of the cells where
    ``mask`` holds, in O(p): ``Σ_{a≠b} (x_a − x_b)(X_a − X_b)ᵀ = 2p Σ_a (x_a − x̄)(X_a − X̄)ᵀ``.
    Positions (N, D), D = 2 or 3 (a static shape), so ``F`` is D × D.

    Returns ``(F, A)`` with ``A = Λ0 Λ0ᵀ / (2p)`` (to judge singularity)."""
    w, c0, c1 = _centred(X0, X1, mask)
    A = jnp.einsum("a,ai,aj->ij", w, c0, c0)
    B = jnp.einsum("a,ai,aj->ij", w, c1, c0)
    return B @ _safe_inverse(A, determinant(A)), A


def spread_ratio(A):
    """The smallest over the largest eigenvalue of the survivors' reference second-moment matrix
    ``A = Λ0 Λ0ᵀ / (2p)`` (D × D, from :func:`deformation_gradient`): 1 for an isotropic spread,
    0 for cells on a line (in 3-D: in a plane or on a line)."""
    w = jnp.linalg.eigvalsh(A)
    return w[0] / jnp.where(w[-1] > 0, w[-1], 1.0)


def deformation_gradient_pairs(X0, X1):
    """Eq. (11) by the direct sum over all ordered pairs (O(p²); for tests)."""
    dim = X0.shape[-1]
    L0 = (X0[:, None, :] - X0[None, :, :]).reshape(-1, dim).T
    L1 = (X1[:, None, :] - X1[None, :, :]).reshape(-1, dim).T
    return L1 @ L0.T @ jnp.linalg.inv(L0 @ L0.T)


def population_growth(X0, X1, mask) -> Deformation:
    """Eqs. (11)–(12) over the cells where ``mask`` holds, with the degenerate cases reported:
    fewer than 3 cells (in 3-D also fewer than 4), a singular ``Λ0 Λ0ᵀ`` (a collinear reference;
    in 3-D a coplanar one), a nearly degenerate reference (:func:`spread_ratio` below
    :data:`DEGENERATE_RATIO`: nearly a line, or in 3-D nearly a plane), ``J <= 0`` or a motion
    that F does not describe (:func:`fit_residual` above :data:`NON_AFFINE_RESIDUAL`: the
    survivors rearranged) give NaN ``g``. In D dimensions ``g = J^(1/D) − 1`` (D = 2: ``sqrt``, D = 3: ``cbrt``)."""
    F, A = deformation_gradient(X0, X1, mask)
    dim = X0.shape[-1]
    p = jnp.sum(mask)
    if dim == 2:
        trace = A[0, 0] + A[1, 1]
        scale = trace * trace
    else:
        trace = jnp.trace(A)
        scale = trace * trace * trace
    det_a = determinant(A)
    eps = jnp.finfo(X0.dtype).eps
    singular = det_a <= 1e3 * eps * scale
    J = determinant(F)
    residual = fit_residual(X0, X1, mask, F)
    status = jnp.where(
        p < (3 if dim == 2 else dim + 1),
        Status.TOO_FEW_SURVIVORS,
        jnp.where(
            singular,
            Status.SINGULAR_REFERENCE,
            jnp.where(
                spread_ratio(A) < DEGENERATE_RATIO,
                Status.DEGENERATE_REFERENCE,
                jnp.where(
                    J <= 0,
                    Status.NONPOSITIVE_JACOBIAN,
                    jnp.where(residual > NON_AFFINE_RESIDUAL, Status.NON_AFFINE, Status.CONVERGED),
                ),
            ),
        ),
    ).astype(jnp.int32)
    ok = status == Status.CONVERGED
    nan = jnp.asarray(jnp.nan, X0.dtype)
    root = jnp.sqrt if dim == 2 else jnp.cbrt
    g = jnp.where(ok, root(jnp.where(ok, J, 1.0)) - 1.0, nan)
    enough = p >= (3 if dim == 2 else dim + 1)
    F = jnp.where(enough, F, nan)
    return Deformation(
        F=F, J=jnp.where(enough, J, nan), g=g, status=status, fit_residual=jnp.where(enough, residual, nan)
    )


def _principal_stretches(F):
    """The principal stretches of ``F`` (..., D, D): its singular values, largest first (the
    square roots of the eigenvalues of ``Fᵀ F``; NaN where ``F`` is)."""
    F = np.asarray(F, dtype=float)
    finite = np.all(np.isfinite(F), axis=(-2, -1))
    safe = np.where(finite[..., None, None], F, 0.0)
    return np.where(finite[..., None], np.linalg.svd(safe, compute_uv=False), np.nan)


def anisotropy(F):
    """The anisotropy of the shrinkage: the largest over the smallest principal stretch of ``F``
    (1 for a uniform shrinkage; NaN where ``F`` is NaN or singular)."""
    s = _principal_stretches(F)
    small = s[..., -1]
    return np.where(small > 0, s[..., 0] / np.where(small > 0, small, 1.0), np.nan)


def a1(d):
    """Curve A1 of Eq. (16): dying cells exert no influence, ``g = 0``."""
    return np.zeros_like(np.asarray(d, dtype=float))


def a2(d, dim: int = 2):
    """Curve A2 of Eq. (16): population area (in 3-D: volume) proportional to the survivors,
    ``g = (1 − d)^(1/D) − 1`` (``sqrt(1 − d) − 1`` in 2-D)."""
    if dim == 2:
        return np.sqrt(1.0 - np.asarray(d, dtype=float)) - 1.0
    if dim != 3:
        raise ParameterError(f"dim must be 2 or 3, got {dim!r}")
    return np.cbrt(1.0 - np.asarray(d, dtype=float)) - 1.0
