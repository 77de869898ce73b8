"""Derivative-based global sensitivity measures (DGSM, Sobol' & Kucherenko 2009) of an emulator:
``ν_i = E[(∂g/∂x_i)²]`` over the design's inputs, from ``jax.grad`` of the emulator's mean, and
for a uniform ``x_i ∈ [a_i, b_i]`` the bound ``S_Ti ≤ (b_i − a_i)² ν_i / (π² V)``,
``V = Var(g)``: a check on the emulated total indices (:mod:`jaxpd.inference.emulated_sobol`)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..studies.design import TABLE1, Design
from .gp import GP, gp_mean

__all__ = ["dgsm"]


def dgsm(gp: GP, n: int = 4096, seed: int = 0, design: Design = TABLE1) -> dict:
    """DGSM of one emulator over the design's inputs: ``ν_i = E[(∂m/∂x_i)²]`` by ``jax.grad`` of
    the GP mean at ``n`` points drawn from the design's distributions (``n`` uniform draws of
    NumPy's generator of ``seed``, scaled by SALib; Table 1's box by default), ``V = Var(m)``
    there, and for a uniform input the upper bound of its total index,
    ``(b_i − a_i)² ν_i / (π² V)`` (NaN for an input of another distribution, whose Poincaré
    constant is not that of the uniform)."""
    from SALib.util import scale_samples

    b = design.box()
    X = scale_samples(np.random.default_rng(seed).uniform(size=(n, design.D)), design.problem())
    grads = np.asarray(jax.vmap(jax.grad(lambda x: gp_mean(gp, x[None])[0]))(jnp.asarray(X)))
    var = float(np.var(np.asarray(gp_mean(gp, X))))
    nu = np.mean(grads**2, axis=0)
    bound = np.where(design.uniform, (b[:, 1] - b[:, 0]) ** 2 * nu / (np.pi**2 * var), np.nan)
    return {"nu": design.named(nu), "bound_ST": design.named(bound), "var": var}
