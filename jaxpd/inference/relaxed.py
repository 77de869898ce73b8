"""``calibrate(..., fit=AlphaFit(method="relaxed"))`` (experimental, API only:
:mod:`jaxpd.experimental`): at every step simulate the differentiable relaxation of the model
(``Settings.removal_window``, ``horizon_edge``) with ``R`` seeds at the current α, with the AD
derivative ``∂g/∂α`` of every simulation (``Settings(derivatives=True)``), and take an optax
L-BFGS step (no line search: each evaluation is a batch of simulations; steps in θ clipped to
±1) on the loss with the seed means of ``g`` and ``∂g/∂α``. The seeds stay the same at every
step (common random numbers), so the loss is a deterministic function of α. When the seed-mean
derivative vanishes the fit stops and says so in ``message``: the relaxation does not carry α
into the final equilibrium (docs/calibration.md). The uncertainty linearises each seed group's
misfit with its own derivative."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..checks import ParameterError
from ..model.params import Settings
from ..studies.seeds import finite_mean
from .surrogate import seed_means

__all__ = ["fit_relaxed", "to_alpha", "check_reachable"]

_FLAT_SLOPE = 1e-4
"""Method "relaxed" stops when every seed-mean ``|∂g/∂α|`` is below this (the seed mean of the
paper's model rises by ~0.3–0.4 per unit α): gradient steps could not move α."""


def to_alpha(theta, bounds):
    """``α = lo + (hi − lo) sigmoid(θ)``: α inside its bounds for every θ."""
    lo, hi = bounds
    return lo + (hi - lo) * jax.nn.sigmoid(theta)


def check_reachable(observed, d, reach, margin):
    """Refuse an observation outside ``[g_min − margin, g_max + margin]`` of its ``d``'s record."""
    for obs, dd in zip(observed, d):
        r = next(x for x in reach if x["d"] == dd)
        if not (r["g_min"] - margin <= obs <= r["g_max"] + margin):
            raise ParameterError(
                f"observed g = {obs:.4f} at d = {dd:.3f} is outside the range the model reaches for "
                f"alpha in the bounds: [{r['g_min']:.4f}, {r['g_max']:.4f}]"
            )


def _gauss_newton(residual, slope) -> float:
    """The change of α that the linearised misfit ``residual + slope Δα`` asks for (least squares)."""
    return -float(np.mean(residual * slope) / max(float(np.mean(slope * slope)), 1e-300))


def _check_settings(settings: Settings, lo: float) -> Settings:
    if not (settings.removal_window > 0 or settings.horizon_edge > 0):
        raise ParameterError(
            "method 'relaxed' needs Settings(removal_window > 0 and/or horizon_edge > 0); "
            "the paper's model (both 0) has dg/dalpha = 0 exactly"
        )
    if settings.removal_window >= 2 * lo:
        raise ParameterError(f"removal_window={settings.removal_window} must be below 2 x the lower alpha bound {lo}")
    return dataclasses.replace(settings, derivatives=True)


def _reach(evaluate, bounds, ds):
    """The range of the seed mean of ``g`` between the model at both bounds, per ``d``."""
    ends = [evaluate(b)[3] for b in bounds]
    return [
        {"d": float(dd), "g_min": min(float(e.g[0, j]) for e in ends), "g_max": max(float(e.g[0, j]) for e in ends)}
        for j, dd in enumerate(ds)
    ]


def _stop(history, step, loss, residual, slope, dloss, tol):
    """``(converged, message)`` when the loop should stop at this step, else ``None``."""
    alpha = history["alpha"][-1]
    if loss < 1e-14 or (step >= 2 and abs(history["alpha"][-1] - history["alpha"][-2]) < tol):
        correction = _gauss_newton(residual, slope)  # ~0 at a solution, not when stuck
        if loss < 1e-14 or abs(correction) < 1e-3:
            return True, "alpha moved less than tol"
        return False, (
            f"alpha stopped moving at {alpha:.4f} while the derivative asks for a correction of "
            f"{correction:+.3g}: the seed-mean AD derivative dg/dalpha "
            f"{np.array2string(slope, precision=2)} is too small to move alpha; use method='surrogate'"
        )
    if not np.isfinite(dloss) or np.max(np.abs(slope)) < _FLAT_SLOPE:
        return False, (
            f"the seed-mean AD derivative dg/dalpha is {np.array2string(slope, precision=2)} at "
            f"alpha = {alpha:.4f}: the relaxed model does not carry alpha into the final equilibrium, so "
            "gradient descent cannot move; use method='surrogate'"
        )
    return None


def fit_relaxed(observed, d, delta, beta, seeds, settings: Settings, fit, options) -> dict:
    """Method "relaxed" (module docstring) with ``fit``'s ``alpha_bounds``, ``steps``, ``tol`` and ``groups``: the
    fields of a :class:`jaxpd.inference.calibrate.Calibration` but ``method`` and ``surrogate``;
    ``options`` (:class:`jaxpd.studies.runner.RunOptions`) run its seed means. The reachable
    range (the model at both bounds) is simulated only when the derivative at the start is
    usable; else ``reachable`` is empty."""
    bounds = fit.alpha_bounds
    lo, hi = bounds
    settings = _check_settings(settings, lo)
    ds = np.unique(d)
    col = np.searchsorted(ds, d)

    def evaluate(alpha):
        m = seed_means([alpha], ds, seeds, delta, beta, settings, options=options)
        return m.g[0][col], m.dg_dalpha[0][col], m.per_seed[:, 0, :][:, col], m

    solver = optax.chain(optax.scale_by_lbfgs(), optax.scale(-1.0), optax.clip(1.0))
    theta = jnp.asarray(0.0)
    state = solver.init(theta)
    history = {"alpha": [], "loss": [], "dloss_dalpha": []}
    converged, message, step, reach = False, f"stopped after {fit.steps} steps", 0, []
    for step in range(fit.steps + 1):
        alpha = float(to_alpha(theta, bounds))
        gbar, slope, per_seed, _ = evaluate(alpha)
        if step == 0 and np.isfinite(slope).all() and np.max(np.abs(slope)) >= _FLAT_SLOPE:
            reach = _reach(evaluate, bounds, ds)  # a usable derivative: are the observations reachable?
            check_reachable(observed, d, reach, margin=1e-3)
        residual = gbar - observed
        loss, dloss = float(np.mean(residual**2)), float(np.mean(2 * residual * slope))
        for k, v in zip(history, (alpha, loss, dloss)):
            history[k].append(v)
        stop = _stop(history, step, loss, residual, slope, dloss, fit.tol)
        if stop is not None:
            converged, message = stop
            break
        if step == fit.steps:
            break
        grad = jnp.asarray(dloss * (hi - lo) * float(jax.nn.sigmoid(theta) * (1 - jax.nn.sigmoid(theta))))
        updates, state = solver.update(grad, state, theta)
        theta = optax.apply_updates(theta, updates)
    group_alphas = []
    if fit.groups > 1 and len(seeds) >= 2 * fit.groups and np.max(np.abs(slope)) >= _FLAT_SLOPE:
        for part in np.array_split(np.arange(len(seeds)), fit.groups):
            group_alphas.append(alpha + _gauss_newton(finite_mean(per_seed[part])[0] - observed, slope))
    alpha_std = (
        float(np.std(group_alphas, ddof=1) / np.sqrt(len(group_alphas))) if len(group_alphas) > 1 else float("nan")
    )
    return dict(
        alpha=history["alpha"][-1],
        alpha_std=alpha_std,
        steps=step,
        loss=history["loss"][-1],
        history=history,
        converged=converged,
        reachable=reach,
        group_alphas=group_alphas,
        message=message,
    )
