"""Fit the cell-scale shrinkage ``α`` to observed population shrinkage ``g`` (one value or a
curve ``g(d)``) by gradient descent with optax.

``method="surrogate"``: simulate the paper's model on an α grid with ``R`` seeds, fit the smooth
surrogate of the seed mean (:mod:`jaxpd.inference.surrogate`) and differentiate it. α stays inside its
bounds through ``α = lo + (hi − lo) sigmoid(θ)``; L-BFGS (optax) runs until ``|Δα| < tol`` or
``steps``. The uncertainty is the spread of the estimates from disjoint groups of seeds (each
with its own surrogate, no new simulations), divided by ``√groups``.

``method="relaxed"`` (experimental, API only: :mod:`jaxpd.experimental`): at every step simulate
the differentiable relaxation of the model (``Settings.removal_window``, ``horizon_edge``) with ``R`` seeds
at the current α, with the AD
derivative ``∂g/∂α`` of every simulation (``Settings(derivatives=True)``), and take an optax
L-BFGS step (no line search: each evaluation is a batch of simulations; steps in θ clipped to
±1) on the loss with the seed means of ``g`` and ``∂g/∂α``. The seeds stay the same at every
step (common random numbers), so the loss is a deterministic function of α. When the seed-mean
derivative vanishes the fit stops and says so in ``message``: the relaxation does not carry α
into the final equilibrium (docs/calibration.md), so this is what happens at
the windows measured so far. The uncertainty linearises each seed group's misfit with its own
derivative.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..checks import ParameterError
from ..model.params import Settings
from ..studies.design import PARAM_RANGES
from ..studies.seeds import SeedMeans, finite_mean
from .surrogate import Surrogate, chebyshev_eval, fit_surrogate, seed_means, simulate_design

__all__ = ["Calibration", "CalibrationError", "calibrate", "fit_alpha", "POOR_SURROGATE"]


class CalibrationError(RuntimeError):
    """The simulations ran but cannot calibrate ``α``: the surrogate of their seed mean is too
    poor (its held-out error is a large part of the range of ``g`` it should resolve)."""


POOR_SURROGATE = 0.25
"""The surrogate is refused when its held-out RMSE exceeds this fraction of the range of the
simulated seed means over the α grid."""

NOISY_MEANS = 0.5
"""... or when, at some death fraction, the standard error of the simulated seed means exceeds
this fraction of their range over the α grid (the curve it would fit is mostly seed noise)."""


class Calibration(NamedTuple):
    """``alpha`` the estimate, ``alpha_std`` its standard error over seed groups, ``steps``
    optimiser steps, ``loss`` the final mean squared misfit, ``method``, ``history`` (α and loss
    per step), ``converged`` (the stopping rule fired before ``steps``), ``reachable`` the range
    of ``g`` the model reaches over the α bounds (per ``d``), ``surrogate`` (method
    "surrogate"), ``group_alphas`` the per-group estimates, ``posterior`` a
    :class:`jaxpd.inference.posterior.Posterior` when asked for."""

    alpha: float
    alpha_std: float
    steps: int
    loss: float
    method: str
    history: dict
    converged: bool
    reachable: list
    surrogate: Surrogate | None
    group_alphas: list
    message: str = ""
    posterior: object = None


def _observations(observed, d):
    observed = np.atleast_1d(np.asarray(observed, float))
    d = np.atleast_1d(np.asarray(d, float))
    if d.size == 1 and observed.size > 1:
        d = np.full(observed.size, d[0])
    if observed.shape != d.shape:
        raise ParameterError(f"observed g ({observed.size} values) and d ({d.size} values) must pair up")
    if not np.all(np.isfinite(observed)):
        raise ParameterError("observed g must be finite numbers")
    if np.any(observed <= -1.0) or np.any(observed > 1.0):
        raise ParameterError(f"observed g must lie in (-1, 1] (g = sqrt(J) - 1), got {observed}")
    if np.any(d < 0) or np.any(d > 1):
        raise ParameterError(f"d must lie in [0, 1], got {d}")
    return observed, d


@functools.partial(jax.jit, static_argnames=("model", "bounds"))
def _lbfgs_step(theta, state, coef, observed, d, model, bounds):
    solver = optax.lbfgs()
    loss = functools.partial(_loss, coef=coef, observed=observed, d=d, model=model, bounds=bounds)
    value, grad = optax.value_and_grad_from_state(loss)(theta, state=state)
    updates, state = solver.update(grad, state, theta, value=value, grad=grad, value_fn=loss)
    theta = optax.apply_updates(theta, updates)
    return theta, state, loss(theta)


def _to_alpha(theta, bounds):
    lo, hi = bounds
    return lo + (hi - lo) * jax.nn.sigmoid(theta)


def _loss(theta, coef, observed, d, model, bounds):
    return jnp.mean((model(coef, _to_alpha(theta, bounds), d) - observed) ** 2)


def fit_alpha(model, coef, observed, d, bounds, *, steps: int = 50, tol: float = 1e-5, start: float | None = None):
    """Minimise ``mean((model(coef, α, d_i) − observed_i)²)`` over ``α ∈ bounds`` with optax
    L-BFGS on ``θ``, ``α = lo + (hi − lo) sigmoid(θ)``, one jitted step per iteration.

    ``model`` is a hashable (static) JAX function of the array pytree ``coef``, a scalar α and
    the array ``d``. Stops when α moves less than ``tol``. Returns
    ``(alpha, steps, loss, history, converged)``."""
    bounds = (float(bounds[0]), float(bounds[1]))
    lo, hi = bounds
    obs, dd = jnp.asarray(observed), jnp.asarray(d)
    theta = jnp.asarray(0.0 if start is None else float(np.log((start - lo) / (hi - start))))
    state = optax.lbfgs().init(theta)
    history = {"alpha": [float(_to_alpha(theta, bounds))], "loss": [float(_loss(theta, coef, obs, dd, model, bounds))]}
    converged, step = False, 0
    for step in range(1, steps + 1):
        theta, state, value = _lbfgs_step(theta, state, coef, obs, dd, model, bounds)
        history["alpha"].append(float(_to_alpha(theta, bounds)))
        history["loss"].append(float(value))
        if abs(history["alpha"][-1] - history["alpha"][-2]) < tol or history["loss"][-1] < 1e-14:
            converged = True
            break
    return history["alpha"][-1], step, history["loss"][-1], history, converged


def _simulated_range(means: SeedMeans, d):
    """Per observed ``d``: the least and greatest simulated seed mean over the α grid (the nearest
    simulated death fraction), and the largest standard error of those means."""
    out = []
    for dd in np.unique(d):
        j = int(np.argmin(np.abs(means.d - dd)))
        lo, hi = int(np.argmin(means.g[:, j])), int(np.argmax(means.g[:, j]))
        out.append(
            {
                "d": float(dd),
                "g_min": float(means.g[lo, j]),
                "g_max": float(means.g[hi, j]),
                "se_ends": float(max(means.se[lo, j], means.se[hi, j])),
                "se_max": float(np.max(means.se[:, j])),
                "from": "simulated seed means on the alpha grid",
            }
        )
    return out


def _check_reachable(observed, d, reach, margin):
    for obs, dd in zip(observed, d):
        r = next(x for x in reach if x["d"] == dd)
        if not (r["g_min"] - margin <= obs <= r["g_max"] + margin):
            raise ParameterError(
                f"observed g = {obs:.4f} at d = {dd:.3f} is outside the range the model reaches for "
                f"alpha in the bounds: [{r['g_min']:.4f}, {r['g_max']:.4f}]"
            )


def surrogate_model(coef, alpha, d):
    """The Chebyshev surrogate as a static function of its traced pytree ``coef = (c, lo, hi)``
    (:func:`surrogate_coef`), a scalar α and the death fractions ``d``."""
    c, lo, hi = coef
    alpha = jnp.broadcast_to(alpha, jnp.shape(d))
    return chebyshev_eval(c, lo, hi, jnp.stack([alpha, jnp.asarray(d, alpha.dtype)], axis=-1))


def surrogate_coef(sur: Surrogate):
    """The traced arguments of :func:`surrogate_model` for a Chebyshev :class:`Surrogate`."""
    return (
        sur.coef,
        jnp.asarray([sur.alpha_range[0], sur.d_range[0]]),
        jnp.asarray([sur.alpha_range[1], sur.d_range[1]]),
    )


def calibrate(
    observed,
    d=0.5,
    *,
    delta: float = 1.08,
    beta: float = 0.5,
    method: str = "surrogate",
    seeds=64,
    settings: Settings = Settings(),
    alpha_bounds=PARAM_RANGES["alpha"],
    grid: int = 15,
    steps: int = 50,
    tol: float = 1e-5,
    groups: int = 4,
    lanes: int | None = None,
    means: SeedMeans | None = None,
    posterior: bool = False,
    observed_se=None,
    observed_n: int = 1,
    joint: bool = False,
    design: int = 64,
    executor=None,
) -> Calibration:
    """Estimate ``α`` from observed ``g`` at death fraction(s) ``d`` (see the module docstring).

    ``method="surrogate"`` (the default, and what ``jaxpd calibrate`` runs) differentiates a
    surrogate of the seed mean. ``method="relaxed"`` is experimental (:mod:`jaxpd.experimental`):
    it needs ``Settings(removal_window > 0 and/or horizon_edge > 0)``, and because the seed-mean
    AD derivative of the relaxed model vanishes it stops and says so in ``message`` rather than
    move α (docs/calibration.md).

    ``seeds``: a count (seeds ``0 … R−1``) or the list of seeds to simulate with; ``means``:
    precomputed :func:`jaxpd.inference.surrogate.seed_means` on the α grid (skips the simulations).

    ``posterior=True`` adds the posterior of α (:func:`jaxpd.inference.posterior.alpha_posterior`; the
    observation is ``observed_n`` tissues averaged with standard error ``observed_se``), or with
    ``joint=True`` that of ``(δ, α, β)`` from ``design`` simulated points of Table 1's box
    (:func:`jaxpd.inference.posterior.joint_posterior`). The posterior's reachability test (with its
    likelihood's margin) then replaces the point estimate's. ``executor`` (a Dask client) computes
    the surrogate's and the joint design's simulations on a cluster
    (:func:`jaxpd.inference.surrogate.simulate_design`)."""
    observed, d = _observations(observed, d)
    if posterior:
        from .observations import check_posterior_args

        check_posterior_args(observed, d, observed_se, observed_n, joint, design, method)
    if method not in ("surrogate", "relaxed"):
        raise ParameterError(f"method must be 'surrogate' or 'relaxed', got {method!r}")
    lo, hi = map(float, alpha_bounds)
    if not (0 < lo < hi <= 1):
        raise ParameterError(f"alpha_bounds must satisfy 0 < lo < hi <= 1, got {alpha_bounds}")
    settings.validate()
    seeds = np.arange(int(seeds)) if np.ndim(seeds) == 0 else np.asarray(seeds, int)
    if method == "relaxed":
        return _calibrate_relaxed(observed, d, delta, beta, seeds, settings, (lo, hi), steps, tol, groups, lanes)
    if means is None:
        means = seed_means(
            np.linspace(lo, hi, grid), np.unique(d), seeds, delta, beta, settings, lanes=lanes, executor=executor
        )
    sur = fit_surrogate(means)
    reach = _simulated_range(means, d)
    span = max(r["g_max"] - r["g_min"] for r in reach)
    if not np.isfinite(sur.holdout_rmse) or sur.holdout_rmse > POOR_SURROGATE * span:
        raise CalibrationError(
            f"the surrogate of the seed mean is too poor to calibrate with: its held-out RMSE "
            f"{sur.holdout_rmse:.3g} exceeds {POOR_SURROGATE:g} × the range {span:.3g} of the simulated seed means "
            "over alpha; simulate more seeds, a larger scene or a finer alpha grid"
        )
    for r in reach:
        if r["se_max"] > NOISY_MEANS * (r["g_max"] - r["g_min"]):
            raise CalibrationError(
                f"the surrogate of the seed mean is too poor to calibrate with: at d = {r['d']:.3f} the standard "
                f"error of the simulated seed means reaches {r['se_max']:.3g}, more than {NOISY_MEANS:g} × their "
                f"range {r['g_max'] - r['g_min']:.3g} over alpha (g(alpha) is mostly seed noise); simulate more "
                "seeds or a larger scene"
            )
    post = None
    if posterior:
        post = _posterior(
            means,
            observed,
            d,
            (lo, hi),
            observed_se=observed_se,
            observed_n=observed_n,
            joint=joint,
            design=design,
            seeds=seeds,
            settings=settings,
            lanes=lanes,
            executor=executor,
        )
    else:
        _check_reachable(observed, d, reach, margin=max(2 * max(r["se_ends"] for r in reach), 1e-3))
    alpha, n_steps, loss, history, converged = fit_alpha(
        surrogate_model, surrogate_coef(sur), observed, d, (lo, hi), steps=steps, tol=tol
    )
    group_alphas = []
    if groups > 1 and len(seeds) >= 2 * groups:
        for part in np.array_split(np.arange(len(seeds)), groups):
            part_sur = fit_surrogate(means.select(seeds=part))
            a, *_ = fit_alpha(
                surrogate_model, surrogate_coef(part_sur), observed, d, (lo, hi), steps=steps, tol=tol, start=alpha
            )
            group_alphas.append(a)
    alpha_std = (
        float(np.std(group_alphas, ddof=1) / np.sqrt(len(group_alphas))) if len(group_alphas) > 1 else float("nan")
    )
    return Calibration(
        alpha=alpha,
        alpha_std=alpha_std,
        steps=n_steps,
        loss=loss,
        method=method,
        history=history,
        converged=converged,
        reachable=reach,
        surrogate=sur,
        group_alphas=group_alphas,
        posterior=post,
        message="alpha moved less than tol" if converged else f"stopped after {n_steps} steps",
    )


def _posterior(
    means: SeedMeans,
    observed,
    d,
    bounds,
    *,
    observed_se=None,
    observed_n=1,
    joint=False,
    design=64,
    seeds=None,
    settings=None,
    lanes=None,
    executor=None,
):
    """The posterior that :func:`jaxpd.inference.calibrate.calibrate` asks for: of ``α`` from the grid
    simulations ``means``, or (``joint``) of ``(δ, α, β)`` from ``design`` new simulated points
    at the observed ``d`` with ``seeds``."""
    from .observations import joint_design
    from .posterior import alpha_model, alpha_posterior, joint_model, joint_posterior

    if not joint:
        return alpha_posterior(
            alpha_model(means), observed, d, observed_se=observed_se, observed_n=observed_n, bounds=bounds
        )
    samples = joint_design(design)
    ds = np.unique(d)
    per_seed = simulate_design(samples, ds, seeds, settings, lanes=lanes, executor=executor)
    return joint_posterior(
        joint_model(samples, ds, per_seed), observed, d, observed_se=observed_se, observed_n=observed_n
    )


FLAT_SLOPE = 1e-4
"""Method "relaxed" stops when every seed-mean ``|∂g/∂α|`` is below this (the seed mean of the
paper's model rises by ~0.3–0.4 per unit α): gradient steps could not move α."""


def _gauss_newton(residual, slope) -> float:
    """The change of α that the linearised misfit ``residual + slope Δα`` asks for (least squares)."""
    return -float(np.mean(residual * slope) / max(float(np.mean(slope * slope)), 1e-300))


def _calibrate_relaxed(observed, d, delta, beta, seeds, settings: Settings, bounds, steps, tol, groups, lanes):
    """``method="relaxed"`` (module docstring). The reachable range (the model at both bounds)
    is simulated only when the derivative at the start is usable; else ``reachable`` is empty."""
    lo, hi = bounds
    if not (settings.removal_window > 0 or settings.horizon_edge > 0):
        raise ParameterError(
            "method 'relaxed' needs Settings(removal_window > 0 and/or horizon_edge > 0); "
            "the paper's model (both 0) has dg/dalpha = 0 exactly"
        )
    if settings.removal_window >= 2 * lo:
        raise ParameterError(f"removal_window={settings.removal_window} must be below 2 x the lower alpha bound {lo}")
    settings = dataclasses.replace(settings, derivatives=True)
    ds = np.unique(d)
    col = np.searchsorted(ds, d)

    def evaluate(alpha):
        m = seed_means([alpha], ds, seeds, delta, beta, settings, lanes=lanes)
        return m.g[0][col], m.dg_dalpha[0][col], m.per_seed[:, 0, :][:, col], m

    solver = optax.chain(optax.scale_by_lbfgs(), optax.scale(-1.0), optax.clip(1.0))
    theta = jnp.asarray(0.0)
    state = solver.init(theta)
    history = {"alpha": [], "loss": [], "dloss_dalpha": []}
    converged, message, step, reach = False, f"stopped after {steps} steps", 0, []
    for step in range(steps + 1):
        alpha = float(_to_alpha(theta, bounds))
        gbar, slope, per_seed, _ = evaluate(alpha)
        if step == 0 and np.isfinite(slope).all() and np.max(np.abs(slope)) >= FLAT_SLOPE:
            # a usable derivative: check that the observations are reachable (the model at the bounds)
            ends = [evaluate(lo)[3], evaluate(hi)[3]]
            reach = [
                {
                    "d": float(dd),
                    "g_min": min(float(e.g[0, j]) for e in ends),
                    "g_max": max(float(e.g[0, j]) for e in ends),
                }
                for j, dd in enumerate(ds)
            ]
            _check_reachable(observed, d, reach, margin=1e-3)
        residual = gbar - observed
        loss = float(np.mean(residual**2))
        dloss = float(np.mean(2 * residual * slope))
        history["alpha"].append(alpha)
        history["loss"].append(loss)
        history["dloss_dalpha"].append(dloss)
        correction = _gauss_newton(residual, slope)  # ~0 at a solution, not when stuck
        if loss < 1e-14 or (step >= 2 and abs(history["alpha"][-1] - history["alpha"][-2]) < tol):
            if loss < 1e-14 or abs(correction) < 1e-3:
                converged, message = True, "alpha moved less than tol"
            else:
                message = (
                    f"alpha stopped moving at {alpha:.4f} while the derivative asks for a correction of "
                    f"{correction:+.3g}: the seed-mean AD derivative dg/dalpha "
                    f"{np.array2string(slope, precision=2)} is too small to move alpha; use method='surrogate'"
                )
            break
        if not np.isfinite(dloss) or np.max(np.abs(slope)) < FLAT_SLOPE:
            message = (
                f"the seed-mean AD derivative dg/dalpha is {np.array2string(slope, precision=2)} at "
                f"alpha = {alpha:.4f}: "
                "the relaxed model does not carry alpha into the final equilibrium, so gradient descent "
                "cannot move; use method='surrogate'"
            )
            break
        if step == steps:
            break
        grad = jnp.asarray(dloss * (hi - lo) * float(jax.nn.sigmoid(theta) * (1 - jax.nn.sigmoid(theta))))
        updates, state = solver.update(grad, state, theta)
        theta = optax.apply_updates(theta, updates)
    group_alphas = []
    if groups > 1 and len(seeds) >= 2 * groups and np.max(np.abs(slope)) >= FLAT_SLOPE:
        for part in np.array_split(np.arange(len(seeds)), groups):
            group_alphas.append(alpha + _gauss_newton(finite_mean(per_seed[part])[0] - observed, slope))
    alpha_std = (
        float(np.std(group_alphas, ddof=1) / np.sqrt(len(group_alphas))) if len(group_alphas) > 1 else float("nan")
    )
    return Calibration(
        alpha=history["alpha"][-1],
        alpha_std=alpha_std,
        steps=step,
        loss=history["loss"][-1],
        method="relaxed",
        history=history,
        converged=converged,
        reachable=reach,
        surrogate=None,
        group_alphas=group_alphas,
        message=message,
    )
