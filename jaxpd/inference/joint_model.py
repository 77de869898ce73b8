"""The Table-1 emulator of :func:`jaxpd.inference.posterior.joint_posterior`: the seed mean and
seed spread of ``g`` over ``(δ, α, β, d)``, Gaussian processes (:mod:`jaxpd.inference.gp`; the
prediction is :mod:`jaxpd.inference.design_emulator`'s) or tensor Chebyshev polynomials
(:mod:`jaxpd.inference.surrogate`), fitted to a Sobol design of Table 1's box
(:func:`jaxpd.inference.observations.joint_design`) simulated at the observed death fractions.

It keeps ``d`` as an input of one GP (a curve ``g(d)`` is one smooth function of it) where the
design emulator fits one GP per ``(output, d)``: the two give different numbers, and the
posterior benchmark of docs/posterior.md was measured with this one."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from ..checks import ParameterError
from ..studies.design import INPUTS, PARAM_RANGES
from ..studies.seeds import masked_moments, pooled_correlation
from .design_emulator import _predict as _gp_predict
from .gp import fit_gp
from .surrogate import chebyshev_eval, chebyshev_lstsq

__all__ = ["JointModel", "joint_model", "NAMES"]

NAMES = INPUTS  # the joint posterior's parameters: Table 1's inputs


class JointModel(NamedTuple):
    """Seed mean and seed spread of ``g`` over ``x = (δ, α, β, d)``, of ``kind`` ``"gp"`` (GPs of
    :mod:`jaxpd.inference.gp`: ``mean_fit``, ``spread_fit``; the emulator's error is the mean GP's
    predictive variance at ``x``) or ``"chebyshev"`` (tensor Chebyshev coefficients on the box
    ``lo``/``hi``; the error is the held-out mean-squared error ``emulator_var``); ``corr`` across
    the design's ``d``; the design ``samples`` (C, 3), ``d`` (D,), ``per_seed`` (R, C, D);
    ``fit_error`` the errors on design points never fitted."""

    kind: str
    mean_fit: object
    spread_fit: object
    lo: np.ndarray
    hi: np.ndarray
    emulator_var: float
    corr: np.ndarray
    samples: np.ndarray
    d: np.ndarray
    per_seed: np.ndarray
    fit_error: dict

    def predict(self, x):
        """Seed mean, emulator variance and seed spread of ``g`` at ``x`` (..., 4) (JAX)."""
        return _predict(self.kind, self._fits(), x)

    def _fits(self):
        return (self.mean_fit, self.spread_fit, jnp.asarray(self.lo), jnp.asarray(self.hi), self.emulator_var)


def _predict(kind, fits, x):
    """The GPs' prediction is the design emulator's (one ``_predict`` for every GP emulator); the
    tensor Chebyshev's error is its held-out mean-squared error."""
    mean_fit, spread_fit, lo, hi, emulator_var = fits
    if kind == "gp":
        m, v, s = (t[..., 0] for t in _gp_predict((mean_fit,), (spread_fit,), jnp.reshape(x, (-1, 4))))
        return tuple(jnp.reshape(t, jnp.shape(x)[:-1]) for t in (m, v, s))
    m, s = (chebyshev_eval(c, lo, hi, x) for c in (mean_fit, spread_fit))
    return m, jnp.full(jnp.shape(m), emulator_var), jnp.maximum(s, 1e-6)


def _design_points(samples, d):
    C, D = len(samples), len(d)
    return np.concatenate([np.repeat(samples, D, axis=0), np.tile(d, C)[:, None]], axis=1)  # (C D, 4)


def _fit_pair(kind, x, y, s, w, lo, hi, degrees):
    """Mean and spread fits of ``kind`` to seed means ``y`` and spreads ``s`` at ``x``."""
    if kind == "gp":
        bounds = np.stack([lo, hi], axis=1)
        return fit_gp(x, y, bounds), fit_gp(x, s, bounds)
    return chebyshev_lstsq(x, y, lo, hi, degrees, w), chebyshev_lstsq(x, s, lo, hi, tuple(min(k, 2) for k in degrees))


def joint_model(
    samples, d, per_seed, *, kind: str = "gp", degrees=(2, 3, 1, None), holdout: float = 0.2, seed: int = 0
) -> JointModel:
    """Fit the joint model to simulations ``per_seed`` (R, C, D) at design ``samples`` (C, 3) ×
    death fractions ``d`` (D,): GPs of the seed means and seed spreads (``kind="gp"``), or weighted
    least squares (weights ``1/se``) of tensor Chebyshev polynomials of ``degrees`` in ``(δ, α, β,
    d)`` (``None``: ``D − 1``; lowered to fewer coefficients than half the points). First fitted
    without a random ``holdout`` fraction of the design points, to measure its error on them."""
    if kind not in ("gp", "chebyshev"):
        raise ParameterError(f"kind must be 'gp' or 'chebyshev', got {kind!r}")
    samples, d, per_seed = np.asarray(samples, float), np.asarray(d, float), np.asarray(per_seed, float)
    mean, var, n = masked_moments(per_seed, np.isfinite(per_seed))  # (C, D)
    ok = (n > 1).ravel()  # the spread needs two seeds
    se = np.sqrt(var / np.maximum(n, 1)).ravel()
    x, y, s = _design_points(samples, d), mean.ravel(), np.sqrt(var).ravel()
    lo = np.array([*(PARAM_RANGES[k][0] for k in NAMES), d.min()])
    hi = np.array([*(PARAM_RANGES[k][1] for k in NAMES), d.max() if len(d) > 1 else d.min() + 1.0])
    degrees = tuple(len(d) - 1 if k is None else k for k in degrees)
    while np.prod(np.add(degrees, 1)) >= 0.5 * ok.sum() and max(degrees) > 1:
        degrees = tuple(max(k - 1, 1) if k == max(degrees) else k for k in degrees)
    test_c = np.zeros(len(samples), bool)
    test_c[np.random.default_rng(seed).permutation(len(samples))[: max(1, int(round(holdout * len(samples))))]] = True
    test, train, w = np.repeat(test_c, len(d)) & ok, ~np.repeat(test_c, len(d)) & ok, 1.0 / np.maximum(se, 1e-6)
    probe = JointModel(
        kind,
        *_fit_pair(kind, x[train], y[train], s[train], w[train], lo, hi, degrees),
        lo,
        hi,
        0.0,
        None,
        samples,
        d,
        per_seed,
        {},
    )
    m_test, v_test, _ = probe.predict(jnp.asarray(x[test]))
    err = np.asarray(m_test) - y[test]
    rmse = float(np.sqrt(np.mean(err**2)))
    fit_error = {
        "kind": kind,
        "holdout_rmse": rmse,
        "holdout_max_abs": float(np.max(np.abs(err))),
        **(
            {"holdout_z_rms": float(np.sqrt(np.mean(err**2 / (np.asarray(v_test) + se[test] ** 2))))}
            if kind == "gp"
            else {}
        ),
        "n_test_points": int(test.sum()),
        "seed_se_median": float(np.median(se[ok])),
    }
    if kind == "chebyshev":
        fit_error["degrees"] = list(degrees)
    return JointModel(
        kind,
        *_fit_pair(kind, x[ok], y[ok], s[ok], w[ok], lo, hi, degrees),
        lo,
        hi,
        rmse**2 if kind == "chebyshev" else 0.0,
        pooled_correlation(per_seed),
        samples,
        d,
        per_seed,
        fit_error,
    )
