"""The prior of a sampled posterior: the design's distributions (``unif``: flat), truncated to the
design's box (:meth:`jaxpd.studies.design.Design.box`, where the emulators are fitted), as one
traced log density that serves every design (:func:`log_prior` of :func:`prior_arrays`), and each
name's moments and density curve for the record and the figure (:func:`prior_summary`)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..studies.design import Design

__all__ = ["prior_arrays", "log_prior", "prior_summary"]

_CURVE_POINTS = 101
"""Points of each name's prior density curve in the record (what the marginals figure draws)."""


def prior_arrays(design: Design):
    """Per name: weights of the Gaussian, lognormal and triangular terms, their ``(μ, σ)`` and
    the triangle's ``(a, c, b)``, as arrays (one traced log density serves every design)."""
    rows = []
    for dist, b in zip(design.dists, design.bounds):
        gauss = (b[2], b[3]) if dist == "truncnorm" else (b[0], b[1]) if dist in ("norm", "lognorm") else (0.0, 1.0)
        tri = (b[0], b[0] + b[2] * (b[1] - b[0]), b[1]) if dist == "triang" else (0.0, 0.5, 1.0)
        rows.append(
            [
                float(dist in ("norm", "truncnorm", "lognorm")),
                float(dist == "lognorm"),
                float(dist == "triang"),
                *gauss,
                *tri,
            ]
        )
    return jnp.asarray(np.asarray(rows, float))


def log_prior(x, prior):
    """The log prior density (up to a constant) at ``x`` (k,) of :func:`prior_arrays` ``prior``;
    0 for a flat one."""
    w_gauss, w_log, w_tri, mu, sd, a, c, b = prior.T
    safe = jnp.where(w_log > 0, x, 1.0)
    t = jnp.where(w_log > 0, jnp.log(safe), x)
    tiny = jnp.finfo(x.dtype).tiny
    tri = jnp.where(
        x < c,
        jnp.log(jnp.maximum(x - a, tiny)) - jnp.log(jnp.maximum(c - a, tiny)),
        jnp.log(jnp.maximum(b - x, tiny)) - jnp.log(jnp.maximum(b - c, tiny)),
    )
    return jnp.sum(w_gauss * (-0.5 * ((t - mu) / sd) ** 2) - w_log * jnp.log(safe) + w_tri * tri)


def _moments(prior_row, dist, lo, hi, points: int = 2001):
    """Mean, sd and the density on a grid of one name's prior truncated to ``[lo, hi]``: exact for
    a uniform, else by the trapezoid rule."""
    curve = np.linspace(lo, hi, _CURVE_POINTS)
    if dist == "unif":
        return 0.5 * (lo + hi), (hi - lo) / np.sqrt(12.0), curve, np.full(_CURVE_POINTS, 1.0 / (hi - lo))
    grid = np.linspace(lo, hi, points)[1:-1]
    logp = np.asarray(jax.vmap(lambda v: log_prior(v[None], prior_row))(jnp.asarray(grid)))
    p = np.exp(logp - logp.max())
    p /= np.trapezoid(p, grid)
    m = np.trapezoid(p * grid, grid)
    return m, np.sqrt(np.trapezoid(p * (grid - m) ** 2, grid)), curve, np.interp(curve, grid, p)


def prior_summary(design: Design, box) -> list:
    """Per name of ``design``: its prior's record (distribution, parameters, box, mean, sd, and the
    density ``{"x", "p"}`` on :data:`_CURVE_POINTS` points) on ``box`` (k, 2)."""
    prior, out = prior_arrays(design), []
    for i, (dist, b) in enumerate(zip(design.dists, design.bounds)):
        lo, hi = map(float, box[i])
        m, sd, x, p = _moments(prior[i : i + 1], dist, lo, hi)
        out.append(
            {
                "dist": dist,
                "params": list(b),
                "box": [lo, hi],
                "mean": float(m),
                "sd": float(sd),
                "density": {"x": x.tolist(), "p": np.asarray(p, float).tolist()},
            }
        )
    return out
