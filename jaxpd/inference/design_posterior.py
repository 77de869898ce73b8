"""The posterior over a study design's own names (any of :data:`jaxpd.studies.design.MODEL_INPUTS`,
any number of them) given observations of any outputs, sampled by NUTS on Gaussian-process
emulators.

The design's training design ``design.sample(train_N)`` × ``seeds`` is simulated through
:func:`jaxpd.studies.runner.run_study` (resumable under ``out/study``); for every observed output
one GP of the seed mean ``μ`` and one of the seed spread ``s`` (standard deviation over seeds)
are fitted over the names' box (:func:`jaxpd.inference.gp.fit_gp`; the dummy γ enters nothing and
is left out). The likelihood is that of :mod:`jaxpd.inference.posterior`, with the observed
outputs in the place of the death fractions of a curve:

    y ~ N(μ(θ), Σ(θ)),   Σ_ij = ρ_ij s_i(θ) s_j(θ) / n + δ_ij (e_i²(θ) + se_i²)

``y`` the observations (:class:`jaxpd.inference.observations.Observations`: one per output, all
at the design's fixed values), ``n`` the tissues each averages, ``ρ`` the correlation of the
outputs over seeds (one tissue gives all of them; pooled over the design points), ``e²`` the
mean GP's predictive variance and ``se`` each observation's own standard error. The prior is
the design's distributions (``unif``: flat), truncated to the design's box
(:meth:`jaxpd.studies.design.Design.box`, where the emulators are fitted), and the draws come
from :func:`jaxpd.inference.sampling.sample` (NUTS where the extra is installed) with its
diagnostics (split R̂, bulk ESS, divergences). The result is
:class:`jaxpd.inference.result.Posterior`, its intervals :data:`jaxpd.inference.result.INTERVAL`.

* :func:`design_posterior`: every argument checked, then simulate, fit and sample.
* :func:`jaxpd.inference.design_emulator.fit_design_emulator` and :func:`posterior_from_emulator`:
  the two halves.
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ..checks import ParameterError
from ..model.params import Settings
from ..studies.design import Design
from ..studies.runner import RunOptions
from ..studies.seeds import masked_moments
from .design_emulator import DesignEmulator, Training, _check_fit_args, _predict, fit_design_emulator
from .observations import Observations, check_observations, reach
from .posterior import log_likelihood
from .result import Posterior, from_draws
from .sampling import Sampler, sample

__all__ = ["check_design_posterior", "posterior_from_emulator", "design_posterior"]


# --------------------------------------------------------------------------- the prior


def _prior_arrays(design: Design):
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


def _log_prior(x, prior):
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


def _log_posterior(x, data):
    """Log likelihood (the module docstring) plus log prior at ``x`` (k,)."""
    means, spreads, corr, y, ov, n, prior = data
    m, v, s = _predict(means, spreads, x[None])
    return log_likelihood(m[0], s[0], corr, v[0], y, ov, n) + _log_prior(x, prior)


def _prior_moments(prior, box, points: int = 2001):
    """Mean and sd of each name's prior (truncated to the box), by the trapezoid rule."""
    out = []
    for i, (lo, hi) in enumerate(box):
        grid = np.linspace(lo, hi, points)[1:-1]
        logp = np.asarray(jax.vmap(lambda v: _log_prior(v[None], prior[i : i + 1]))(jnp.asarray(grid)))
        p = np.exp(logp - logp.max())
        p /= np.trapezoid(p, grid)
        m = np.trapezoid(p * grid, grid)
        out.append((float(m), float(np.sqrt(np.trapezoid(p * (grid - m) ** 2, grid)))))
    return out


# --------------------------------------------------------------------------- the posterior


def _columns(emulator: DesignEmulator, obs: Observations) -> list:
    """The emulator's column of each observation: its output, at the emulator's ``d`` (an
    observation at another ``d`` is refused: the design's simulations are all at one)."""
    missing = [o for o in obs.outputs if o not in emulator.outputs]
    if missing:
        raise ParameterError(
            f"observations: {', '.join(missing)} not emulated (the emulator has {', '.join(emulator.outputs)})"
        )
    for o, d in obs.keys():
        if d is not None and abs(d - emulator.d) > 1e-9:
            raise ParameterError(
                f"observations: {o} at d = {d:g}, but the design's simulations are at d = {emulator.d:g}; "
                "observe at the design's d (or leave d out)"
            )
    return [emulator.outputs.index(o) for o in obs.outputs]


def _reach(emulator: DesignEmulator, obs: Observations, cols):
    """:func:`jaxpd.inference.observations.reach` with the range of the simulated seed means of
    each observed column and the likelihood sd at its widest (seed spread / n, emulator variance
    and se², largest over the design points)."""
    mean, _, _ = masked_moments(emulator.per_seed, np.isfinite(emulator.per_seed))
    _, v, s = (np.asarray(t) for t in emulator.predict(emulator.samples))
    simulated = [mean[np.isfinite(emulator.per_seed[..., j]).any(axis=0), j] for j in cols]
    sd_total = [float(np.sqrt(s[:, j].max() ** 2 / obs.n + v[:, j].max() + ov)) for j, ov in zip(cols, obs.variances)]
    return reach(obs, simulated, sd_total)


def _likelihood(emulator: DesignEmulator, obs: Observations, corr, prior_moments) -> dict:
    """The noise terms, the emulators' errors and the prior, for the record."""
    design, box = emulator.design, emulator.box
    return {
        "observed_n": obs.n,
        "corr_across_outputs": corr.tolist(),
        "outputs": list(obs.outputs),
        "emulator": {o: emulator.fit_error[o] for o in obs.outputs},
        "prior": {
            nm: {"dist": dist, "params": list(b), "box": box[i].tolist(), "mean": prior_moments[i][0]}
            for i, (nm, dist, b) in enumerate(zip(emulator.names, design.dists, design.bounds))
        },
        "d": emulator.d,
        "fixed": design.fixed_values(),
        "seeds": emulator.seeds.tolist(),
        "train_points": int(len(emulator.samples)),
    }


def posterior_from_emulator(emulator: DesignEmulator, observations, *, sampler: Sampler = Sampler()) -> Posterior:
    """The posterior over the emulator's names given ``observations``
    (:func:`jaxpd.inference.observations.check_observations`; every observed output must be
    emulated, at the emulator's ``d``), sampled by ``sampler``
    (:func:`jaxpd.inference.sampling.sample`: NUTS where the extra is installed). An observation
    further than the reach margin outside what the simulations reach is refused
    (:class:`jaxpd.checks.ParameterError`)."""
    obs = check_observations(observations)
    cols = _columns(emulator, obs)
    sampler.checked()
    records = _reach(emulator, obs, cols)
    corr = emulator.corr[np.ix_(cols, cols)]
    prior = _prior_arrays(emulator.design)
    data = (
        tuple(emulator.mean[j] for j in cols),
        tuple(emulator.spread[j] for j in cols),
        jnp.asarray(corr),
        jnp.asarray(obs.values),
        jnp.asarray(obs.variances),
        float(obs.n),
        prior,
    )
    draws = sample(_log_posterior, emulator.box, sampler, data)
    moments = _prior_moments(prior, emulator.box)
    constant = [
        f"{o} does not vary over the design (beyond rounding): its observation says nothing about the names"
        for o in obs.outputs
        if emulator.fit_error[o]["constant"]
    ]
    likelihood = _likelihood(emulator, obs, corr, moments)
    sds = [s for _, s in moments]
    return from_draws(
        emulator.names, draws, sds, obs, likelihood, warmup=sampler.n_warmup, problems=constant, reach=records
    )


def check_design_posterior(
    design, observations, seeds, settings=Settings(), out=None, *, training=Training(), d=None, sampler=Sampler()
) -> Observations:
    """Every argument of :func:`design_posterior` that can be checked before any simulation
    (:class:`jaxpd.checks.ParameterError` naming it); returns the observations."""
    obs = check_observations(observations)
    _check_fit_args(design, seeds, settings, training, d)
    sampler.checked()
    if out is not None and not isinstance(out, (str, Path)):
        raise ParameterError(f"out must be a folder (a path) or None, got {out!r}")
    return obs


def design_posterior(
    design: Design,
    observations,
    seeds,
    settings: Settings = Settings(),
    out=None,
    *,
    training: Training = Training(),
    d: float | None = None,
    sampler: Sampler = Sampler(),
    options: RunOptions = RunOptions(progress=False),
) -> Posterior:
    """The posterior over ``design.names`` given ``observations`` (a list of ``(output, value[,
    se])``, all at the design's fixed values, or :class:`jaxpd.inference.observations.Observations`):
    every argument is checked first (:class:`jaxpd.checks.ParameterError` naming it), then
    :func:`jaxpd.inference.design_emulator.fit_design_emulator` (the observed outputs,
    ``training``, ``seeds``, ``settings``, ``out``, run as ``options`` says) and :func:`posterior_from_emulator` by
    ``sampler``. See the module docstring."""
    obs = check_design_posterior(design, observations, seeds, settings, out, training=training, d=d, sampler=sampler)
    outputs = tuple(dict.fromkeys(obs.outputs))
    emulator = fit_design_emulator(design, outputs, seeds, settings, out, training=training, d=d, options=options)
    return posterior_from_emulator(emulator, obs, sampler=sampler)
