"""Fit the cell-scale shrinkage ``α`` to observed population shrinkage ``g`` (one value or a
curve ``g(d)``) by gradient descent with optax.

``method="surrogate"``: simulate the paper's model on an α grid with ``R`` seeds, fit the smooth
surrogate of the seed mean (:mod:`jaxpd.inference.surrogate`) and differentiate it. α stays inside its
bounds through ``α = lo + (hi − lo) sigmoid(θ)``; L-BFGS (optax) runs until ``|Δα| < tol`` or
``steps``. The uncertainty is the spread of the estimates from disjoint groups of seeds (each
with its own surrogate, no new simulations), divided by ``√groups``.

``method="relaxed"`` (experimental, API only: :mod:`jaxpd.experimental`): gradient descent
through the differentiable relaxation of the model, :mod:`jaxpd.inference.relaxed`.

How α is fitted is one :class:`AlphaFit`; the posterior asked for beside it one
:class:`PosteriorRequest` (both checked once, where they are made).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..checks import ParameterError
from ..model.params import Settings
from ..studies.design import PARAM_RANGES
from ..studies.runner import RunOptions
from ..studies.seeds import SeedMeans
from .relaxed import check_reachable, fit_relaxed, to_alpha
from .surrogate import QUIET, Surrogate, chebyshev_eval, fit_surrogate, seed_means, simulate_design

__all__ = ["Calibration", "CalibrationError", "AlphaFit", "PosteriorRequest", "calibrate"]


class CalibrationError(RuntimeError):
    """The simulations ran but cannot calibrate ``α``: the surrogate of their seed mean is too
    poor (its held-out error is a large part of the range of ``g`` it should resolve)."""


_POOR_SURROGATE = 0.25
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


def _loss(theta, coef, observed, d, model, bounds):
    return jnp.mean((model(coef, to_alpha(theta, bounds), d) - observed) ** 2)


def _fit_alpha(model, coef, observed, d, bounds, *, steps: int = 50, tol: float = 1e-5, start: float | None = None):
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
    history = {"alpha": [float(to_alpha(theta, bounds))], "loss": [float(_loss(theta, coef, obs, dd, model, bounds))]}
    converged, step = False, 0
    for step in range(1, steps + 1):
        theta, state, value = _lbfgs_step(theta, state, coef, obs, dd, model, bounds)
        history["alpha"].append(float(to_alpha(theta, bounds)))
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


@dataclass(frozen=True)
class AlphaFit:
    """How :func:`calibrate` fits ``α``: ``method`` ``"surrogate"`` (the default, what ``jaxpd
    calibrate`` runs) or ``"relaxed"`` (experimental); ``alpha_bounds`` ``(lo, hi)``, ``0 < lo <
    hi <= 1``; ``grid`` α values simulated for the surrogate; at most ``steps`` optimiser steps,
    stopping when α moves less than ``tol``; ``groups`` disjoint seed groups for the standard
    error. Checked when made (:class:`jaxpd.checks.ParameterError` naming the field)."""

    method: str = "surrogate"
    alpha_bounds: tuple = PARAM_RANGES["alpha"]
    grid: int = 15
    steps: int = 50
    tol: float = 1e-5
    groups: int = 4

    def __post_init__(self):
        if self.method not in ("surrogate", "relaxed"):
            raise ParameterError(f"method must be 'surrogate' or 'relaxed', got {self.method!r}")
        lo, hi = map(float, self.alpha_bounds)
        if not (0 < lo < hi <= 1):
            raise ParameterError(f"alpha_bounds must satisfy 0 < lo < hi <= 1, got {self.alpha_bounds}")
        object.__setattr__(self, "alpha_bounds", (lo, hi))


@dataclass(frozen=True)
class PosteriorRequest:
    """The posterior :func:`calibrate` adds to its point estimate: the observation is
    ``observed_n`` tissues averaged with standard error ``observed_se`` (``None``: none); of α
    alone (:func:`jaxpd.inference.posterior.alpha_posterior`), or with ``joint`` of ``(δ, α, β)``
    from ``design`` simulated points of Table 1's box
    (the one emulator of Table 1's design, :func:`jaxpd.inference.design_posterior.posterior_from_emulator`)."""

    observed_se: object = None
    observed_n: int = 1
    joint: bool = False
    design: int = 64


def _check_surrogate(sur: Surrogate, reach) -> None:
    """Refuse a surrogate too poor to calibrate with (:data:`_POOR_SURROGATE`, :data:`NOISY_MEANS`)."""
    span = max(r["g_max"] - r["g_min"] for r in reach)
    if not np.isfinite(sur.holdout_rmse) or sur.holdout_rmse > _POOR_SURROGATE * span:
        raise CalibrationError(
            f"the surrogate of the seed mean is too poor to calibrate with: its held-out RMSE "
            f"{sur.holdout_rmse:.3g} exceeds {_POOR_SURROGATE:g} × the range {span:.3g} of the simulated seed means "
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


def _group_alphas(means: SeedMeans, seeds, observed, d, fit: AlphaFit, alpha: float) -> list:
    """The estimates of disjoint seed groups, each with its own surrogate (no new simulations)."""
    out = []
    if fit.groups > 1 and len(seeds) >= 2 * fit.groups:
        for part in np.array_split(np.arange(len(seeds)), fit.groups):
            coef = surrogate_coef(fit_surrogate(means.select(seeds=part)))
            a, *_ = _fit_alpha(
                surrogate_model, coef, observed, d, fit.alpha_bounds, steps=fit.steps, tol=fit.tol, start=alpha
            )
            out.append(a)
    return out


def calibrate(
    observed,
    d=0.5,
    *,
    delta: float = 1.08,
    beta: float = 0.5,
    seeds=64,
    settings: Settings = Settings(),
    fit: AlphaFit = AlphaFit(),
    posterior: PosteriorRequest | None = None,
    means: SeedMeans | None = None,
    options: RunOptions = QUIET,
    scene=None,
) -> Calibration:
    """Estimate ``α`` from observed ``g`` at death fraction(s) ``d`` as ``fit`` says (see the
    module docstring). ``fit.method="relaxed"`` is experimental (:mod:`jaxpd.inference.relaxed`):
    it needs ``Settings(removal_window > 0 and/or horizon_edge > 0)``, and because the seed-mean
    AD derivative of the relaxed model vanishes it stops and says so in ``message`` rather than
    move α (docs/calibration.md).

    ``seeds``: a count (seeds ``0 … R−1``) or the list of seeds to simulate with; ``means``:
    precomputed :func:`jaxpd.inference.surrogate.seed_means` on the α grid (skips the simulations).
    ``posterior`` (a :class:`PosteriorRequest`) adds the posterior; its reachability test (with
    its likelihood's margin) then replaces the point estimate's. ``options``
    (:class:`jaxpd.studies.runner.RunOptions`) run the surrogate's and the joint design's
    simulations (:func:`jaxpd.inference.surrogate.simulate_design`), e.g. on a cluster with an
    ``executor`` (a Dask client); ``scene`` (a :class:`jaxpd.studies.study_scene.StudyScene`) puts
    every seed on a scene file's cells, so that a tissue's α is fitted on its own scene (one that
    keeps its dying set: at its own ``d`` only)."""
    observed, d = _observations(observed, d)
    if posterior is not None:
        from .observations import check_posterior_args

        p = posterior
        check_posterior_args(observed, d, p.observed_se, p.observed_n, p.joint, p.design, fit.method)
    settings.validate()
    if scene is not None and fit.method == "relaxed":
        raise ParameterError("fit method 'relaxed' runs on the packing only, not on a scene")
    if scene is not None:
        scene.check_d(d)
    seeds = np.arange(int(seeds)) if np.ndim(seeds) == 0 else np.asarray(seeds, int)
    if fit.method == "relaxed":
        fields = fit_relaxed(observed, d, delta, beta, seeds, settings, fit, options)
        return Calibration(method="relaxed", surrogate=None, **fields)
    if means is None:
        grid = np.linspace(*fit.alpha_bounds, fit.grid)
        means = seed_means(grid, np.unique(d), seeds, delta, beta, settings, options=options, scene=scene)
    sur = fit_surrogate(means)
    reach = _simulated_range(means, d)
    _check_surrogate(sur, reach)
    post = None
    if posterior is not None:
        post = _posterior(means, observed, d, fit.alpha_bounds, posterior, (seeds, settings, options, scene))
    else:
        check_reachable(observed, d, reach, margin=max(2 * max(r["se_ends"] for r in reach), 1e-3))
    alpha, n_steps, loss, history, converged = _fit_alpha(
        surrogate_model, surrogate_coef(sur), observed, d, fit.alpha_bounds, steps=fit.steps, tol=fit.tol
    )
    groups = _group_alphas(means, seeds, observed, d, fit, alpha)
    return Calibration(
        alpha=alpha,
        alpha_std=float(np.std(groups, ddof=1) / np.sqrt(len(groups))) if len(groups) > 1 else float("nan"),
        steps=n_steps,
        loss=loss,
        method=fit.method,
        history=history,
        converged=converged,
        reachable=reach,
        surrogate=sur,
        group_alphas=groups,
        posterior=post,
        message="alpha moved less than tol" if converged else f"stopped after {n_steps} steps",
    )


def _posterior(means: SeedMeans, observed, d, bounds, request: PosteriorRequest, run):
    """The posterior that :func:`calibrate` asks for: of ``α`` from the grid simulations
    ``means``, or (``request.joint``) of ``(δ, α, β)`` from ``request.design`` new simulated
    points at the observed ``d`` (``run``: seeds, settings, run options, scene)."""
    from .design_posterior import JOINT_SAMPLER, posterior_from_emulator
    from .emulator import emulator_from_simulations
    from .observations import g_curve, joint_design
    from .posterior import alpha_model, alpha_posterior

    noise = dict(observed_se=request.observed_se, observed_n=request.observed_n)
    if not request.joint:
        return alpha_posterior(alpha_model(means), observed, d, bounds=bounds, **noise)
    seeds, settings, options, scene = run
    samples, ds = joint_design(request.design), np.unique(d)
    per_seed = simulate_design(samples, ds, seeds, settings, options=options, scene=scene)
    emulator = emulator_from_simulations(samples, ds, per_seed, seeds=seeds)  # Table 1's design, g(d)
    obs = g_curve(observed, d, request.observed_se, request.observed_n)
    return posterior_from_emulator(emulator, obs, sampler=JOINT_SAMPLER)
