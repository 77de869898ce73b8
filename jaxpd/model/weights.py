"""The bond weights of the differentiable relaxation of the paper's model (opt-in through
``Settings``; configured by :mod:`jaxpd.experimental.relaxation`).

Per seed the paper's model gives a ``g`` that is piecewise constant in ``α`` (docs/model.md,
"Path dependence and multistability"): a dying cell is removed at one load step, and where that step falls
jumps with ``α``. Two
weights, both frozen with the bonds of each relaxation (so forces stay those of a fixed
elastic network within a relaxation), make every discrete event continuous:

- **removal fade** (``Settings.removal_window = w``): a dying cell of size ``s = 1 + g`` carries
  ``φ = S((s − α + w/2) / w)``, ``S`` the C¹ smoothstep; it shrinks down to ``α − w/2``, where
  ``φ = 0`` and its removal changes nothing. A bond ``(j, k)`` is weighted by ``φ_j φ_k``
  (symmetric, so ``Σ ΔV_j L_j = 0`` still holds).
- **horizon edge** (``Settings.horizon_edge = ε``): a bond of owner ``j`` at measured distance
  ``r`` is weighted by ``S((δ*_j − r) / (ε δ*_j))``: new bonds appear gradually.

With ``w = ε = 0`` (the defaults) the model is the paper's and no weight is computed:
:func:`relaxation_weights` returns 1 for both slots, so the paper's relaxations never run this
module's arithmetic.
"""

from __future__ import annotations

import jax.numpy as jnp

from ..model.neighbours import Neighbours, horizon

__all__ = ["cell_alpha", "removal_floor", "own_size", "fade", "is_relaxed", "relaxation_weights"]


def _smoothstep(x):
    """``S(x) = 3x² − 2x³`` on ``[0, 1]``, 0 below, 1 above (C¹)."""
    t = jnp.clip(x, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


MIN_CELL_ALPHA = 0.05
"""The smallest α a dying cell's spread may give it (``alpha_spread``)."""


def cell_alpha(alpha, shrink, xp=jnp):
    """Each dying cell's α: ``α`` itself without a spread (``shrink=None``, no arithmetic), else
    ``clip(α shrink, min(0.05, α), 1)``: the clip of ``alpha_spread`` whose lower end never lies
    above α, so a factor of exactly 1 gives α exactly. ``xp``: ``jnp`` in a run, ``np`` for the
    host's checks."""
    if shrink is None:
        return alpha
    return xp.clip(alpha * shrink, xp.minimum(MIN_CELL_ALPHA, alpha), 1.0)


def removal_floor(alpha, window):
    """Size at which a dying cell is removed: ``α`` (paper), ``α − w/2`` (relaxed)."""
    return alpha - 0.5 * window


def own_size(value, radius):
    """A size relative to a cell's own radius (``1 + g``, a floor ``α``) as the size the bonds and
    horizons read, radius over ``r0``: ``value`` itself without radii (``radius=None``, no
    arithmetic: the paper's cells, all of radius ``r0``), else ``ρᵢ value``."""
    return value if radius is None else radius * value


def fade(size, dying, alpha, window):
    """``φ`` per cell: 1 for survivors (and everywhere when ``window == 0``)."""
    if window == 0:
        return jnp.ones_like(size)
    return jnp.where(dying, _smoothstep((size - removal_floor(alpha, window)) / window), 1.0)


def _bond_weights(y, size_measured, nbrs: Neighbours, phi, delta, r0, edge):
    """Weights of the owned and dual slots: ``φ_j φ_k`` times the horizon-edge weight of the
    bond's owner (``j`` for owned slots, the partner for dual ones), measured at ``y`` with the
    sizes of the horizon measurement."""
    n = y.shape[0]
    idx = jnp.minimum(nbrs.idx, n - 1)
    pair = phi[:, None] * phi[idx]
    if edge == 0:
        return pair, pair
    diff = y[idx] - y[:, None, :]
    r = jnp.sqrt(jnp.sum(diff * diff, axis=-1))
    reach = horizon(size_measured, delta, r0)
    own = _smoothstep((reach[:, None] - r) / (edge * reach[:, None]))
    dual = _smoothstep((reach[idx] - r) / (edge * reach[idx]))
    return pair * own, pair * dual


def is_relaxed(settings) -> bool:
    """Whether ``settings`` ask for the differentiable relaxation (``removal_window > 0`` or
    ``horizon_edge > 0``); the paper's model otherwise."""
    return settings.removal_window > 0 or settings.horizon_edge > 0


def relaxation_weights(y_meas, size, size_meas, nbrs: Neighbours, dying, alpha, delta, settings, radius=None):
    """The weights of the owned and dual slots of the bonds frozen at sizes ``size`` from the
    horizon measured at ``y_meas`` with ``size_meas``: ``(1.0, 1.0)`` in the paper's model (no
    arithmetic: a static choice on ``settings``), else :func:`fade` (of the size relative to the
    cell's own radius ``radius``, :func:`own_size`) times :func:`_bond_weights`."""
    if not is_relaxed(settings):
        return 1.0, 1.0
    phi = fade(size if radius is None else size / radius, dying, alpha, settings.removal_window)
    return _bond_weights(y_meas, size_meas, nbrs, phi, delta, settings.material.r0, settings.horizon_edge)
